"""ament_python setup for herding_ros (also works with plain pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'herding_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.yaml')),
    ],
    package_data={PACKAGE: ['sim/default_arena.yaml']},
    install_requires=[
        'setuptools',
        'numpy',
        'casadi>=3.6',
        'proxsuite>=0.6',
        'pyyaml',
        'matplotlib',
    ],
    zip_safe=True,
    maintainer='herding_ros maintainers',
    maintainer_email='maintainers@herding-ros.org',
    description='Noncooperative herding with control barrier functions for ROS 2 Jazzy',
    license='BSD-3-Clause',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'dog_controller = {PACKAGE}.nodes.dog_controller:main',
            f'sheep_simulator = {PACKAGE}.nodes.sheep_simulator:main',
            f'mock_vicon = {PACKAGE}.nodes.mock_vicon:main',
            f'sheep_estimator = {PACKAGE}.nodes.sheep_estimator:main',
            f'herding_sim = {PACKAGE}.nodes.herding_sim:main',
            f'herding_ctl = {PACKAGE}.nodes.herding_ctl:main',
            f'herding_montecarlo = {PACKAGE}.study.montecarlo:main',
            f'herding_oracle = {PACKAGE}.study.oracle:main',
            f'herding_compare = {PACKAGE}.study.paired:main',
        ],
    },
)
