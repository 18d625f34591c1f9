"""rosbag2-compatible (Jazzy, MCAP) recording, offline reading and replay."""
