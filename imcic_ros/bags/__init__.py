"""Runs as rosbag2 bags, on the file side only (no node, no rclpy): the bag writer
(`writer`), opening and recovery (`recovery`), reading and analysing a run (`reader`) and the
plan of a replay (`replay_plan`). The nodes that record and replay bags are in imcic_ros.nodes."""
