"""ROS 1 for a real Baxter: reaching Debian's ROS from the venv, one node per process, the arm over the SDK topics, a stand-in robot for tests."""
