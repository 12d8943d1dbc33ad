from setuptools import find_packages, setup

package_name = 'ilc_motion'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ilc-motion developers',
    maintainer_email='dev@ilc-motion.invalid',
    description=('The experiment side of ilc-motion: the orchestrator, recorder, report, '
                 'replay, offline learning and design tools.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
