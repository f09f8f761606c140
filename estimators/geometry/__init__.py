"""Where things are: tracker frames in the robot base frame, the giver frame, the sensor pose."""
