<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every imcic_ros node (imcic_ros.ros_adapter.use_dds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set a profile file of their own).
  The QoS comes from the nodes' code; this file sets one thing only.

  Transport: not set here. Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which every run of
  this project uses, rmw_fastrtps (Jazzy) turns the built-in transports off and installs its own
  shared-memory and localhost UDPv4 transports, whatever a profile says: a UDPv4-only
  <userTransports> section that stood here (session 6) never took effect, and every run,
  the hour-long recorded soak included, went over shared memory (checked: a sim_node maps
  /dev/shm/fastrtps_* with LOCALHOST, none with SUBNET; py-spy shows
  SharedMemTransport::send under its publishes).

  heartbeatPeriod: reliable writers announce what they hold, and readers acknowledge it, this
  often. Fast DDS's default is 3 s; at 1 kHz with a history of 1000 the nodes then stalled for
  3-5 ms about once a second (acknowledgement of a large batch at once), which made ~0.7 % of
  the realtime steps miss their command. At 100 ms the batches stay small and those stalls go
  (bench/bench_ros.py).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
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
