from setuptools import find_packages, setup

package_name = 'ilc_motion_common'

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
    description=('Shared topic names, QoS profiles, parameter validation and message codecs '
                 'of ilc-motion.'),
    license='Apache-2.0',
)
