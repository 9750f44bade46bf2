"""ROS 2 node modules of exo_description: thin wiring of parameters and topics to the algorithms."""
