<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every imcic_ros node (imcic_ros.ros_adapter.use_dds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set a profile file of their own).
  The QoS comes from the nodes' code; this file sets two things only.

  Transport: UDPv4 alone, not Fast DDS's default of shared memory beside UDP. With shared
  memory a recorded lockstep run degraded after ~20 min (about 1.1 M steps): the simulator spent
  its time re-opening the recorder's port (SharedMemGlobal::open_port_internal under
  push_discard, 100 % system time), fell from ~900 to ~180 steps/s, and the bag lost 9.5 % of its
  messages (bench/bench_soak.py, issue 11; long runs degrading on SHM are also reported
  upstream: ros2/rmw_fastrtps#789). Shared memory also leaves its port files in /dev/shm when a
  process is killed, and they accumulate. Over the loopback the small messages of these nodes
  cost no more CPU per step (bench/bench_session.py); every other ROS 2 process still reaches
  these nodes, since UDP is among every participant's default transports.

  heartbeatPeriod: reliable writers announce what they hold, and readers acknowledge it, this
  often. Fast DDS's default is 3 s; at 1 kHz with a history of 1000 the nodes then stalled for
  3-5 ms about once a second (acknowledgement of a large batch at once), which made ~0.7 % of
  the realtime steps miss their command. At 100 ms the batches stay small and those stalls go
  (bench/bench_ros.py).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>imcic_ros_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="imcic_ros_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>imcic_ros_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="imcic_ros_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
