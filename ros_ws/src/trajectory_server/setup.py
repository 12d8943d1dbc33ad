from glob import glob

from setuptools import find_packages, setup

package_name = 'trajectory_server'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ilc-motion developers',
    maintainer_email='dev@ilc-motion.invalid',
    description=('Serves the repeating reference trajectory, latched, as '
                 'trajectory_msgs/JointTrajectory.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'trajectory_server = trajectory_server.trajectory_server_node:main',
        ],
    },
)
