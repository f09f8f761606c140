"""`handover` subcommands other than the console itself: grasp, eval collaboration / scheduling, ROS options, console bench."""
