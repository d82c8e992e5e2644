"""The controller node and what every node of the package shares on the ROS side: parameter
descriptors, QoS, stamps, the executor, and reading messages from their raw CDR bytes."""
