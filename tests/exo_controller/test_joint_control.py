"""JointControlLoop: which inputs change the reference it follows."""
import numpy as np

from exo_description import load_robot
from exo_controller.joint_control import (GoalInput, JointControlLoop, LoopParams, StateInput,
                                          TrajectoryInput)
from exo_controller.reference import JointTrajectoryReference
from exo_msgs_py.conversions import Level


def test_a_goal_point_under_a_trajectory_law_is_ignored_and_the_trajectory_kept():
    """A goal meant for the planner may reach the controller after the plan it caused."""
    robot = load_robot('rehab4')
    loop = JointControlLoop(robot, LoopParams(law='computed_torque'))
    q = (robot.lower + robot.upper) / 2
    traj = JointTrajectoryReference([0.0, 2.0], [q, q + 0.1])
    loop.set_state(StateInput(q, np.zeros(4), 0.0))
    loop.set_reference(TrajectoryInput(traj, 0.0, 0.0))
    cmd, st = loop.step(0.005, reference=GoalInput([0.3, 0.0, 0.2], 0.005))
    assert st[0].level == Level.WARN and 'goal_point ignored' in st[0].message
    assert loop.mode.value == 'track' and cmd.effort is not None
    cmd, st = loop.step(0.010, state=StateInput(q, np.zeros(4), 0.010))
    assert st[0].level == Level.OK and loop.mode.value == 'track'
