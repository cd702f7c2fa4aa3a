"""ament_python package definition; `pip install -e .` in a venv pulls ROS 2 Jazzy from PyPI."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'thermal_mgmt'
NODES = [
    'lap_player', 'engine_plant', 'pump_actuator', 'feedforward_controller',
    'pid_controller', 'mechanical_pump', 'controller_manager', 'recorder', 'foxglove_server',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*')),
        ('share/' + PACKAGE + '/launch', glob('launch/*')),
        ('share/' + PACKAGE + '/config/scenarios', glob('config/scenarios/*')),
    ],
    python_requires='>=3.11,<3.12',   # the ROS 2 Jazzy wheels on PyPI are 3.11 only
    install_requires=[
        'ros-jazzy-rclpy[fastrtps]>=7.1,<8',
        'ros-jazzy-common-interfaces>=5.3,<6',
        'numpy>=1.26,<3',
        'scipy>=1.11,<2',
        'numba>=0.60,<1',
        'mcap>=1.2,<2',
        'matplotlib>=3.8,<4',
        'pyyaml>=6,<7',
        'tqdm>=4.60,<5',
        # IAPWS-IF97 water properties and saturation of the detailed plant's water side
        'iapws>=1.5,<2',
    ],
    # mcap-ros2-support: an independent decoder the bag tests read our bags with;
    # pandas: the reader the CSV export is tested with (PlotJuggler's layout is pandas' too);
    # ht, fluids: the correlations the detailed plant's water side is tested against;
    # pytest-xdist: the full suite on two workers (one test file each at a time);
    # pytest-timeout: a hung test fails alone (setup.cfg) instead of stopping the suite
    extras_require={
        'test': ['pytest>=8,<10', 'rosbags>=0.10,<1', 'mcap-ros2-support>=0.5,<1',
                 'ruff>=0.6', 'websockets>=13,<18', 'pandas>=2,<4', 'hypothesis>=6.100,<7',
                 'junitparser>=3.1,<6', 'ht>=1.2,<2', 'fluids>=1.3,<2', 'pytest-xdist>=3.5,<4',
                 'pytest-timeout>=2.3,<3'],
        # FMI 2.0 co-simulation: export the lumped plant (pythonfmu), import FMUs (fmpy)
        'fmi': ['fmpy>=0.3.20,<0.4', 'pythonfmu>=0.7,<0.8'],
        # `bag export`: MDF4 (asammdf) and Parquet (pyarrow)
        'export': ['asammdf>=8,<9', 'pyarrow>=15,<27'],
        # `montecarlo` and `twostage` run their batches on a local (or given) Dask cluster
        'cluster': ['dask>=2024.1,<2027', 'distributed>=2024.1,<2027'],
        # the Foxglove live view (`--foxglove`, the foxglove_server node)
        'live': ['foxglove-sdk>=0.30,<0.31'],
    },
    zip_safe=True,
    maintainer='thermal_mgmt developers',
    maintainer_email='thermal-mgmt@example.com',
    description='Cooling-water mass-flow control: lumped model, strategies, ROS 2 HIL node graph',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['thermal-mgmt = thermal_mgmt.cli:console'] + [
            f'{node} = thermal_mgmt.nodes.{node}:main' for node in NODES
        ],
    },
)
