<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every imcic_ros node (imcic_ros.ros_adapter.use_dds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set a profile file of their own).

  heartbeatPeriod: reliable writers announce what they hold, and readers acknowledge it, this
  often. Fast DDS's default is 3 s; at 1 kHz with a history of 1000 the nodes then stalled for
  3-5 ms about once a second (acknowledgement of a large batch at once), which made ~0.7 % of
  the realtime steps miss their command. At 100 ms the batches stay small and those stalls go
  (bench/bench_ros.py). Nothing else is changed: the QoS comes from the nodes' code.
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
