from glob import glob

from setuptools import find_packages, setup

package_name = 'ilc_controller'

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
    description='PD feedback loop and PD-type iterative learning controller (ILC) learner.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pd_controller = ilc_controller.pd_controller_node:main',
            'ilc_learner = ilc_controller.ilc_learner_node:main',
            'jtc_learner = ilc_controller.jtc_learner_node:main',
        ],
    },
)
