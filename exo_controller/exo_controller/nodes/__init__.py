"""ROS 2 node modules of exo_controller: thin wiring of parameters and topics to the algorithms."""
