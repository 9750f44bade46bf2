"""ROS 2 node modules of exo_planner: thin wiring of parameters and topics to the algorithms."""
