"""ament_python build of the ptss_aftc ROS 2 package (two Python packages)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'ptss_aftc'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['ptss_aftc', 'ptss_aftc.*', 'ptss_sim', 'ptss_sim.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.xml')),
        (f'share/{PACKAGE}/config/studies', glob('config/studies/*.yaml')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'rosbags>=0.11.9,<0.12', 'pyyaml', 'matplotlib', 'dask[distributed]'],
    extras_require={'fast': ['numba']},  # batch runs compiled: plant_kernel, aftc_kernel, loop_kernel
    zip_safe=True,
    maintainer='ptss_aftc developers',
    maintainer_email='ptss-aftc@example.org',
    description='Adaptive fuzzy torque control of an electric load simulator, with simulator.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'aftc_controller = ptss_aftc.ros.controller_node:main',
            'els_simulator = ptss_sim.ros.simulator_node:main',
            'bag_report = ptss_aftc.loading.report:main',
            'paper_batch = ptss_sim.batch:main',
            'loading_test = ptss_aftc.ros.loading_test:main',
            'ptss_demo = ptss_sim.ros.demo:main',
            'identify_actuator = ptss_aftc.lab.identify_cli:main',
            'bandwidth_test = ptss_sim.ros.bandwidth_cli:main',
            'lab_acceptance = ptss_sim.closed_loop.acceptance:main',
            'aftc_margins = ptss_aftc.lab.margins_cli:main',
            'robustness_study = ptss_sim.closed_loop.robustness_study:main',
        ],
    },
)
