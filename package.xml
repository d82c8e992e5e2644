<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>imcic_ros</name>
  <version>0.1.0</version>
  <description>
    Impedance control with internal-model-based contact compensation (IMCIC) for a
    simulated 2-DOF arm against a wall: control laws, controller node, simulator node,
    rosbag2 recording, analysis and the imcic command-line tool.
  </description>
  <maintainer email="dev@imcic-ros.org">imcic_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <!-- launch/*.launch.py, on a full ROS 2 install (the ROS wheels of requirements.txt hold none):
       ros2_control_node and its spawners, the URDF's mock_components/GenericSystem
       (hardware_interface), robot_state_publisher, the three controllers of
       config/ros2_control.yaml, and ros2controlcli, whose `ros2 control switch_controllers`
       deactivates effort_controller when imcic_controller exits. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>controller_manager</exec_depend>
  <exec_depend>hardware_interface</exec_depend>
  <exec_depend>joint_state_broadcaster</exec_depend>
  <exec_depend>force_torque_sensor_broadcaster</exec_depend>
  <exec_depend>effort_controllers</exec_depend>
  <exec_depend>ros2controlcli</exec_depend>
  <!-- Python packages with rosdep keys -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- pinocchio: a serial arm's model from its URDF (pip: pin) -->
  <exec_depend>pinocchio</exec_depend>
  <!-- Without a rosdep key (install them with pip, pinned in requirements.txt):
       rosbags (bag writing and reading), mcap (reading a bag whose recorder was killed),
       imageio-ffmpeg (the ffmpeg binary for `imcic animate` MP4 videos),
       dask[distributed] (`imcic sweep` on a LocalCluster or a Dask cluster),
       pyarrow (`imcic sweep`'s runs.parquet and runs.csv). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <!-- Without a rosdep key: mcap-ros2-support (requirements-dev.txt). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
