"""Runs as rosbag2 bags: the recorder node and the bag writer, reading (with recovery and
segments) and replay."""
