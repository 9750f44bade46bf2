"""Position streaming at a configurable rate (paper 000: 20 Hz to EPOS4 profile position)."""
import numpy as np
import pytest

from exo_description import load_robot
from exo_controller.errors import ControllerInputError
from exo_controller.joint_control import (JointControlLoop, StateInput, TrajectoryInput,
                                          load_loop_params)
from exo_controller.position_stream import PositionStream
from exo_controller.reference import JointTrajectoryReference


@pytest.fixture(scope='module')
def robot():
    return load_robot('industrial6')


def test_stream_decimates_a_1khz_loop_to_20hz_without_drift(robot):
    stream = PositionStream(robot, 20.0)
    q = np.zeros(6)
    sent = [k for k in range(10000) if stream.step(k * 1e-3, q) is not None]
    assert len(sent) == 200                                  # 10 s at 20 Hz
    assert np.all(np.diff(sent) == 50)


def test_stream_clamps_to_joint_and_velocity_limits(robot):
    stream = PositionStream(robot, 0.0)
    q = robot.upper + 0.1
    v = robot.velocity_limit * 2
    cmd = stream.step(0.0, q, v)
    np.testing.assert_array_equal(cmd.position, robot.upper)
    np.testing.assert_array_equal(cmd.velocity, robot.velocity_limit)
    assert np.all(cmd.clamped)
    with pytest.raises(ControllerInputError, match='stream_rate_hz'):
        PositionStream(robot, -1.0)


def test_position_law_streams_the_interpolated_reference(robot):
    loop = JointControlLoop(robot, load_loop_params('industrial6', law='position',
                                                    rate_hz=1000.0, command_timeout_s=1e9))
    q0 = np.zeros(6)
    q1 = np.full(6, 0.2)
    traj = JointTrajectoryReference([0.0, 1.0], [q0, q1], np.zeros((2, 6)))
    loop.step(0.0, StateInput(q0, np.zeros(6), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    commands = []
    for k in range(1, 1500):
        cmd, _ = loop.step(k * 1e-3)
        if cmd is not None:
            commands.append((k * 1e-3, cmd))
    assert 29 <= len(commands) <= 31                       # 20 Hz over 1.5 s
    for t, cmd in commands:
        s = traj.sample(t)
        np.testing.assert_allclose(cmd.position, s.q, atol=1e-12)
        np.testing.assert_allclose(cmd.velocity, s.v, atol=1e-12)
        assert cmd.effort is None
    np.testing.assert_allclose(commands[-1][1].position, q1)   # after the end: last point
