"""Where frames come from: replay, simulated givers, NI mate over OSC, ROS TF."""
