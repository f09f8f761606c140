"""What the robot does with an OTP: the reach-to-grasp trajectory, and which person to serve next."""
