<?xml version="1.0"?>
<!--
  The planar two-link arm of imcic_ros's simulator, for a ROS 2 install with ros2_control:
  robot_state_publisher publishes it on /robot_description and the controller manager reads its
  <ros2_control> block (launch/real_arm.launch.py).

  The numbers are the simulator's defaults (imcic_ros/core/parameters.py, SIM_PARAMS): links of
  0.35 m and 0.294 m, uniform rods of 11.17 kg and 6.82 kg, centre of mass at mid-link, inertia
  m*l^2/12 about it (a thin rod: none about its own x axis). The arm moves in the horizontal
  x-y plane of base_link: both joints turn about z, which is also the direction of gravity, so
  gravity puts no torque on them (the simulator's gravity 0). test/test_ros2_control_files.py
  checks every number here against the parameters' defaults.

  Joint limits:
  - position: joint1 covers the half plane in front of the base, where the wall and the task
    are (the task needs -0.11 to 1.14 rad); joint2 the elbow-positive branch (q2 > 0) that the
    controller's inverse kinematics takes, off the stretched (q2 = 0) and folded (q2 = pi)
    singularities (the task needs 1.00 to 2.30 rad);
  - effort: the controller's effort_limit, 300 N*m;
  - velocity: 2 rad/s, about 3.5 times the fastest joint of the task (the elbow, 0.55 rad/s):
    a limiter that reads it (the controller manager's enforce_command_limits) never acts on a
    run that follows its reference, and stops a runaway from gaining speed.
-->
<robot name="imcic_arm">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963" upper="1.5707963" effort="300.0" velocity="2.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="11.17"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.11402708333" iyz="0.0" izz="0.11402708333"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963 0"/>
      <geometry>
        <cylinder length="0.35" radius="0.03"/>
      </geometry>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.05" upper="3.0915927" effort="300.0" velocity="2.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.147 0 0" rpy="0 0 0"/>
      <mass value="6.82"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.04912446" iyz="0.0" izz="0.04912446"/>
    </inertial>
    <visual>
      <origin xyz="0.147 0 0" rpy="0 1.5707963 0"/>
      <geometry>
        <cylinder length="0.294" radius="0.025"/>
      </geometry>
    </visual>
  </link>

  <!-- The tip and the F/T sensor's frame: x along link 2, as the controller's wrench.frame
       `tool` reads a force (rotated by q1 + q2 into base_link). -->
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool_link"/>
    <origin xyz="0.294 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool_link"/>

  <ros2_control name="imcic_arm" type="system">
    <hardware>
      <!-- mock_components/GenericSystem mirrors each command into the state of the same name and
           holds the rest at their initial values: it checks the wiring (controllers, topics,
           remaps), not the law, since nothing moves. A real arm names its own driver's plugin
           here, with that driver's parameters. -->
      <plugin>mock_components/GenericSystem</plugin>
    </hardware>
    <!-- Per joint: the torque the controller commands (bounded by the effort limit) and the
         angle, velocity and torque that joint_state_broadcaster publishes on /joint_states.
         The initial angles are the task's start, the inverse kinematics of the simulator's
         initial_position (0.30, 0.25) m with q2 > 0: on the mock the controller starts there.
         Every state interface has an initial_value: mock_components leaves one without it at
         NaN, and the controller drops every state or wrench that holds a NaN. -->
    <joint name="joint1">
      <command_interface name="effort">
        <param name="min">-300.0</param>
        <param name="max">300.0</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">-0.11483951</param>
      </state_interface>
      <state_interface name="velocity">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="effort">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="joint2">
      <command_interface name="effort">
        <param name="min">-300.0</param>
        <param name="max">300.0</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">1.84858254</param>
      </state_interface>
      <state_interface name="velocity">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="effort">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <!-- The six axes that force_torque_sensor_broadcaster reads as ft_sensor/force.x ... and
         publishes in frame_id tool_link (config/ros2_control.yaml); zero on the mock, the
         unloaded sensor in free space. -->
    <sensor name="ft_sensor">
      <!-- The frame the six axes are in, the tool's: real_arm.launch.py takes the chain's tool
           frame and the broadcaster's frame_id from it. -->
      <param name="frame_id">tool_link</param>
      <state_interface name="force.x">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="force.y">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="force.z">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="torque.x">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="torque.y">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="torque.z">
        <param name="initial_value">0.0</param>
      </state_interface>
      <param name="frame_id">tool_link</param>
    </sensor>
  </ros2_control>
</robot>
