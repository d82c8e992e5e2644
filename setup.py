"""Install script for the imcic_ros ament_python package.

Works both with ``pip install .`` (ROS 2 Jazzy from PyPI) and with ``colcon build``
in a ROS 2 workspace; setup.cfg sends the executables to lib/imcic_ros/ so that
``ros2 run imcic_ros NAME`` finds them.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = 'imcic_ros'

# Executables: `ros2 run imcic_ros NAME` and console scripts of the same name.
# To add one, uncomment (or add) a single line here. The nodes start in imcic_ros/console.py
# (a Ctrl-C while they import and build themselves is a quiet stop too).
CONSOLE_SCRIPTS = [
    'imcic = imcic_ros.cli:main',
    'sim_node = imcic_ros.console:sim_node',
    'controller_node = imcic_ros.console:controller_node',
    'recorder_node = imcic_ros.console:recorder_node',
    'composed_nodes = imcic_ros.console:composed_nodes',
]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(
        include=['imcic_ros', 'imcic_ros.*', 'sim_node', 'sim_node.*'],
        exclude=['test', 'test.*', 'bench', 'bench.*'],
    ),
    package_data={package_name: ['*.yaml', '**/*.yaml', '*.xml', '**/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The profiles, config/ros2_control.yaml and the Foxglove layout.
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml') + glob('config/*.json'))),
        # The arms' URDFs (with the licences of the Panda's and the UR5's) and, for a full ROS 2
        # install, `ros2 launch imcic_ros NAME.launch.py`.
        ('share/' + package_name + '/urdf', sorted(glob('urdf/*.urdf') + glob('urdf/LICENSE.*'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    python_requires='>=3.10',
    install_requires=[
        'numpy>=1.26,<2.5',
        'pyyaml>=6.0,<7',
        'matplotlib>=3.8,<3.12',
        'rosbags>=0.11,<0.12',
        'mcap>=1.6,<2',
        'tqdm>=4.66,<5',
        'imageio-ffmpeg>=0.5,<0.9',  # the ffmpeg binary of `imcic animate --out run.mp4`
        'numba>=0.68,<0.69',
        'dask[distributed]>=2026.1,<2027',  # `imcic sweep`: a LocalCluster or any Dask cluster
        'pyarrow>=20,<27',  # `imcic sweep`: runs.parquet and runs.csv
        'pin>=4.1,<5',  # pinocchio: a serial arm's model from its URDF (imcic_ros/core/robot)
    ],
    # ROS 2 itself (rclpy, the message packages, domain_coordinator) is not listed here: it
    # comes from a ROS 2 install or from the ros-jazzy-* wheels of requirements.txt.
    extras_require={'test': ['pytest>=8', 'pytest-timeout>=2', 'mcap-ros2-support>=0.6,<0.7']},
    zip_safe=False,  # fastdds_profile.xml is handed to Fast DDS as a file path
    maintainer='imcic_ros maintainers',
    maintainer_email='dev@imcic-ros.org',
    description='Impedance control with internal-model contact compensation on a '
                'simulated 2-DOF arm (ROS 2 Jazzy)',
    license='Apache-2.0',
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
