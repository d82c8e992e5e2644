# The ros2_control side of the arm (urdf/imcic_arm.urdf) for launch/real_arm.launch.py: the
# controller manager and the three controllers that imcic_controller talks to. Not a profile of
# imcic_ros's nodes: ros2_control_node and the spawners read it.
#
#   joint_state_broadcaster          /joint_states (position, velocity, effort of every joint)
#   force_torque_sensor_broadcaster  /force_torque_sensor_broadcaster/wrench, remapped onto the
#                                    controller's ft_sensor/wrench
#   effort_controller                /effort_controller/commands: [tau1, tau2] N*m, in the order
#                                    of `joints`; holds the last command it got while active and
#                                    zeros its joints' efforts when deactivated, which the launch
#                                    does when imcic_controller exits
controller_manager:
  ros__parameters:
    # One read-update-write cycle per control period: 1 / control_period (0.001 s).
    update_rate: 1000
    # Commands are clamped to the URDF's limits as well as to the controller's effort_limit
    # (read at start-up only).
    enforce_command_limits: true

    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    force_torque_sensor_broadcaster:
      type: force_torque_sensor_broadcaster/ForceTorqueSensorBroadcaster
    # A forward controller on the effort interfaces: unlike ForwardCommandController, which leaves
    # the last command in place, it writes zero to every joint on deactivation.
    effort_controller:
      type: effort_controllers/JointGroupEffortController

force_torque_sensor_broadcaster:
  ros__parameters:
    # The <sensor> of the URDF's <ros2_control> block: ft_sensor/force.x ... ft_sensor/torque.z.
    sensor_name: ft_sensor
    # The tip's frame, x along link 2: imcic_controller reads it with wrench.frame tool.
    frame_id: tool_link

# `joints` is the one parameter it needs: the type sets the forward controller's interface_name
# to effort itself, over any value given here.
effort_controller:
  ros__parameters:
    joints:
      - joint1
      - joint2
