"""ROS 2 node modules of exo_msgs_py: thin wiring of parameters and topics to the algorithms."""
