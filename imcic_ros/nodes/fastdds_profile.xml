<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every imcic_ros node (imcic_ros.nodes.dds.use_dds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set a profile file of their own).
  The QoS comes from the nodes' code; this file sets three things.

  defaultUnicastLocatorList: the nodes' data (every topic and service) goes over UDPv4, never
  through a shared-memory port. Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which every run of
  this project uses, rmw_fastrtps (Jazzy) turns the built-in transports off and installs its own
  shared-memory and localhost UDPv4 transports whatever a profile says (a <userTransports>
  section has no effect), and a participant then announces a shared-memory port for its readers.
  That port is a lock in /dev/shm shared by every writer to it and its reader's listener thread.
  A reader's process SIGKILLed while it holds that lock (a listener thread just woken) leaves it
  held, and every writer's next send to it waits for Fast DDS's interprocess lock timeout (1 s,
  the BOOST_INTERPROCESS_TIMEOUT_WHEN_LOCKING_DURATION_MS of its thirdparty boost config) before
  it gives up, inside the writer's publish(), and again at its next send: a simulator whose
  controller is SIGKILLed right after a state would take no step, not even a zero-torque one,
  for over a second (test/faults/test_controller_killed.py). A locator list of the participant's
  own is what rmw_fastrtps keeps: with it a node maps no /dev/shm/fastrtps_port* file at all
  (discovery included; test/test_dds_profile.py checks it, with this file less its locator list
  as the control) and sends its data with sendto. Address 0.0.0.0: Fast DDS puts the interfaces the
  transport allows in its place, the loopback under LOCALHOST, every interface under SUBNET, so
  that a node on another host still reaches these (with 127.0.0.1 it would not). The price is
  about 10 % of the lockstep steps per second against shared memory (bench/bench_ros.py); at
  1 kHz in realtime it is within the noise. Not covered: a reader of another process that
  announces a shared-memory port (a node with Fast DDS's defaults, e.g. `ros2 topic echo`) still
  gets the nodes' data through it, and a SIGKILL of that process can still stop a writer for a
  second.

  heartbeatPeriod: reliable writers announce what they hold, and readers acknowledge it, this
  often. With Fast DDS's default of 3 s, at 1 kHz with a deep history the nodes stall for 3-5 ms
  about once a second (the acknowledgement of a large batch at once), and ~0.7 % of the realtime
  steps miss their command. At 100 ms the batches stay small and those stalls go
  (bench/bench_ros.py).

  resourceLimitsQos max_samples -1 (writers and readers): the history the QoS asks for is the
  history in force. Fast DDS caps every writer's and reader's history at 5,000 samples
  (max_samples) whatever the depth, and rmw_fastrtps does not lift the cap: the nodes' keep
  last 10,000 (nodes/qos.py) was 5 s at 1 kHz, not 10 s. A reader whose process is more than
  5,000 samples behind (a recorder or a test probe on a busy machine) lost the newer samples
  for good: its full history refuses them, it never acknowledges them, and the writer moves
  on. With the cap lifted, each history holds its depth: a reader that falls behind by up to
  its depth loses nothing, and one further behind loses the oldest (test/test_dds_profile.py
  checks both, with this file less its resourceLimitsQos as the control).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="imcic_ros_participant" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>0.0.0.0</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
    <data_writer profile_name="imcic_ros_writer" is_default_profile="true">
      <topic>
        <resourceLimitsQos>
          <max_samples>-1</max_samples>
        </resourceLimitsQos>
      </topic>
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
    <data_reader profile_name="imcic_ros_reader" is_default_profile="true">
      <topic>
        <resourceLimitsQos>
          <max_samples>-1</max_samples>
        </resourceLimitsQos>
      </topic>
    </data_reader>
  </profiles>
</dds>
