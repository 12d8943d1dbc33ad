from setuptools import find_packages, setup

package_name = 'ilc_composition'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ilc-motion developers',
    maintainer_email='dev@ilc-motion.invalid',
    description='Composed lockstep host: slider_sim and pd_controller as two nodes in one '
                'process, on one executor.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lockstep_host = ilc_composition.lockstep_host:main',
        ],
    },
)
