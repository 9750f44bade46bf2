"""ROS 2 node modules of exo_hardware: thin wiring of parameters and topics to the algorithms."""
