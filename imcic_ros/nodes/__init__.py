"""The package's ROS 2 nodes (the controller, the recorder, the replay) and what every node
shares on the ROS side: QoS (`qos`), parameter descriptors (`ros_parameters`), raw intake
(`intake`), the executor (`executor`), the Fast DDS profile (`dds`), sim time (`sim_clock`),
the process wrapper (`process`), logging (`log`) and realtime scheduling (`scheduling`)."""
