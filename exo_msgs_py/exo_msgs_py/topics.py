"""Topic and service names of the suite's graph (docs/contract.md, "Topics").

Relative names, so that a namespace or a remap places a whole arm.
"""
from __future__ import annotations

__all__ = [
    'JOINT_STATES', 'CABLE_STATES', 'GOAL_PATH', 'GOAL_JOINT', 'GOAL_POINT', 'JOINT_TRAJECTORY',
    'PLANNED_PATH', 'JOINT_COMMAND', 'CABLE_COMMAND', 'DIAGNOSTICS', 'ROBOT_DESCRIPTION',
    'MARKERS', 'SRV_ENABLE', 'SRV_DISABLE', 'SRV_RESET_FAULT', 'SRV_QUICK_STOP', 'CLOCK',
]

JOINT_STATES = 'joint_states'
CABLE_STATES = 'cable_states'
GOAL_PATH = 'goal_path'
GOAL_JOINT = 'goal_joint'
GOAL_POINT = 'goal_point'
JOINT_TRAJECTORY = 'joint_trajectory'
PLANNED_PATH = 'planned_path'
JOINT_COMMAND = 'joint_command'
CABLE_COMMAND = 'cable_command'
DIAGNOSTICS = 'diagnostics'
ROBOT_DESCRIPTION = 'robot_description'
MARKERS = 'robot_markers'
CLOCK = '/clock'

# Services of the hardware bridge, relative to its node name (std_srvs/Trigger).
SRV_ENABLE = 'hardware_bridge/enable'
SRV_DISABLE = 'hardware_bridge/disable'
SRV_RESET_FAULT = 'hardware_bridge/reset_fault'
SRV_QUICK_STOP = 'hardware_bridge/quick_stop'
