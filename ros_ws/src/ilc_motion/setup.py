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
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ilc-motion developers',
    maintainer_email='dev@ilc-motion.invalid',
    description=('The experiment side of ilc-motion: the orchestrator, recorder, report, '
                 'replay, offline learning and design tools.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_experiment = ilc_motion.run_experiment:main',
            'build_report = ilc_motion.build_report:main',
            'replay_bag = ilc_motion.replay_bag:main',
            'learn_from_bag = ilc_motion.learn_from_bag:main',
            'analyze_convergence = ilc_motion.analyze_convergence:main',
            'simulate_laws = ilc_motion.simulate_laws:main',
            'robustness_study = ilc_motion.robustness_study:main',
            'soak = ilc_motion.soak:main',
            'estimate_frequency_response = ilc_motion.estimate_frequency_response:main',
            'law_tables = ilc_motion.law_tables:main',
            'param_reference = ilc_motion.param_reference:main',
            'demo_jtc_bag = ilc_motion.demo_jtc_bag:main',
        ],
    },
)
