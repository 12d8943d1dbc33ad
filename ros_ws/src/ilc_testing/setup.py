from setuptools import find_packages, setup

package_name = 'ilc_testing'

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
    description=('Test helpers shared by the tests of the ilc-motion packages (pytest '
                 'set-up, law test helpers).'),
    license='Apache-2.0',
)
