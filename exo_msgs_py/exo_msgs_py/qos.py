"""Named QoS profiles, one per kind of stream; node code never passes a bare depth.

- state streams (`joint_states`, `cable_states`): sensor style, best effort would lose samples a
  controller needs, so reliable with a short history and volatile durability;
- commands (`joint_command`, `cable_command`): reliable, a short history so a recorder sees
  every sample; consumers act on the latest value only;
- `LATEST` is for a consumer that acts on the newest sample only and whose callback is slow
  (e.g. a QP per command): depth 1, so a backlog is dropped instead of worked off late;
- plans (`joint_trajectory`, `planned_path`): reliable, transient local so a late controller
  still gets the plan that is in force;
- goals (`goal_*`): reliable, volatile, a short history: a goal is not replayed to a node that
  starts later (an old goal must not move the arm);
- the description: reliable, transient local, depth 1 (like robot_state_publisher);
- diagnostics: reliable, a small history.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

__all__ = ['STATE', 'COMMAND', 'LATEST', 'PLAN', 'GOAL', 'DESCRIPTION', 'DIAGNOSTICS', 'CLOCK']

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
PLAN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
GOAL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
DESCRIPTION = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)
