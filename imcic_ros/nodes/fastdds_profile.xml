<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every imcic_ros node (imcic_ros.ros_adapter.use_dds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set a profile file of their own).
  The QoS comes from the nodes' code; this file sets two things.

  defaultUnicastLocatorList: the nodes' data (every topic and service) goes over UDPv4, never
  through a shared-memory port. Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which every run of
  this project uses, rmw_fastrtps (Jazzy) turns the built-in transports off and installs its own
  shared-memory and localhost UDPv4 transports whatever a profile says (a UDPv4-only
  <userTransports> section that stood here in session 6 never took effect), and a participant then
  announces a shared-memory port for its readers. That port is a lock in /dev/shm shared by every
  writer to it and its reader's listener thread. A reader's process SIGKILLed while it held that
  lock (a listener thread that had just been woken) leaves it held, and every writer's next send
  to it waits for Fast DDS's interprocess lock timeout (1 s, the
  BOOST_INTERPROCESS_TIMEOUT_WHEN_LOCKING_DURATION_MS of its thirdparty boost config) before it
  gives up, inside the writer's publish(), and again at its next send. That is what stopped a
  simulator whose controller was SIGKILLed right after a state (test_controller_killed, 2 of 12
  kills beside another test process, once in CI on 2026-12-21): no step, no zero-torque step, for
  over a second. Measured with a bare rclpy pair (a publisher as fast as it can, a reliable
  subscriber SIGKILLed at a random moment, 40 kills each way): over shared memory 2 of 40 kills
  stopped the publisher (publish() calls of 1.0 + 2.0 s, and 1.0 + 1.0 + 2.0 s); with this list 0
  of 40 with 127.0.0.1, and 0 of 40 with 0.0.0.0 (this file). A locator list of the participant's
  own is what rmw_fastrtps keeps: with it a node maps no /dev/shm/fastrtps_port* file at all
  (discovery included; test_nodes.py checks it, with this file's writer section alone as the
  control) and sends its data with sendto. Address 0.0.0.0: Fast DDS puts the interfaces the
  transport allows in its place, the loopback under LOCALHOST, every interface under SUBNET, so
  that a node on another host still reaches these. Checked with a subscriber in another network
  namespace (a veth pair, SUBNET, ROS_STATIC_PEERS): it received 46,767 of a publisher's messages
  with this file, 41,107 with no profile, 0 with 127.0.0.1 in its place.
  The price, bench/bench_ros.py, two rounds each way on one machine (UDP with 127.0.0.1, which
  under LOCALHOST sends to the same address as 0.0.0.0): lockstep 2,558 and 2,494 steps/s over
  shared memory, 2,294 and 2,292 over UDP (-10 %), round trip p50 344/353 µs against 386/392 µs;
  realtime at 1 kHz no difference the noise shows (latency p50, median of 3 runs, 363 and 321 µs
  against 362 and 370 µs; late steps 0.00 % in the median either way). Left: a reader of another
  process that announces a shared-memory port (a node with Fast DDS's defaults, e.g. `ros2 topic
  echo`) still gets the nodes' data through it, and a SIGKILL of that process can still stop a
  writer for a second.

  heartbeatPeriod: reliable writers announce what they hold, and readers acknowledge it, this
  often. Fast DDS's default is 3 s; at 1 kHz with a history of 1000 the nodes then stalled for
  3-5 ms about once a second (acknowledgement of a large batch at once), which made ~0.7 % of
  the realtime steps miss their command. At 100 ms the batches stay small and those stalls go
  (bench/bench_ros.py).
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
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
