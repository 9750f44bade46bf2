"""exo_controller.replay: offline replay is deterministic and the tick/delivery rule holds.

The input bag is written here (joint_states at 500 Hz with a deterministic wobble and one
joint_trajectory); a small PD+gravity controller defined in this file is the oracle: its
outputs are recomputed independently from the input arrays with the documented rule (tick k
at t0 + k/rate, inputs with receive time <= tick delivered first). The suite's own controller
(cable4 + allocator) runs through `bag_replay` and through `controller_from_config`.
"""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from exo_controller.replay import (ControllerOutput, ReplayTopics, controller_from_config,
                                   replay_bag)
from exo_description.errors import ModelError
from exo_description.model import load_robot
from exo_msgs_py.bag import BagError, BagWriter, TopicNotFoundError
from exo_msgs_py.bag.types import joint_state_cdr, typestore
from ros_harness import find_executable

NAMES = ('j1', 'j2')
KP = np.array([40.0, 25.0])
KD = np.array([4.0, 2.5])
MGL = np.array([3.1, 1.2])
T0_NS = 1_700_000_000_000_000_000
STATE_HZ = 500.0


class PdGravityStep:
    """tau = Kp (q_d - q) - Kd v + m g l cos(q), q_d linear between trajectory points."""

    joint_names = NAMES

    def __init__(self) -> None:
        self.q = self.v = self.traj = None
        self.rejected = []

    def on_joint_state(self, state, t_s):
        self.q, self.v = state.position, state.velocity

    def on_trajectory(self, trajectory, start_s, t_s):
        self.traj = (trajectory, start_s)

    def on_goal_point(self, point, t_s):
        raise AssertionError('no goal points in this bag')

    def on_rejected(self, what, reason, t_s):
        self.rejected.append((what, reason))

    def step(self, t_s):
        if self.q is None:
            return None
        if self.traj is None:
            q_d = self.q
        else:
            traj, start_s = self.traj
            q_d = np.array([np.interp(t_s - start_s, traj.times_s, traj.positions[:, j])
                            for j in range(len(NAMES))])
        tau = KP * (q_d - self.q) - KD * self.v + MGL * np.cos(self.q)
        return ControllerOutput(NAMES, effort=tau)


def _state(k: int) -> tuple:
    t = k / STATE_HZ
    q = np.array([0.3 * math.sin(2.0 * t), 0.2 * math.cos(3.0 * t) + 1e-3 * math.sin(97.0 * k)])
    v = np.array([0.6 * math.cos(2.0 * t), -0.6 * math.sin(3.0 * t)])
    return q, v


def _trajectory_cdr(stamp_ns: int) -> bytes:
    ts = typestore()
    T = ts.types
    pts = [T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.array([0.5 * i, -0.25 * i]), velocities=np.empty(0), accelerations=np.empty(0),
        effort=np.empty(0), time_from_start=T['builtin_interfaces/msg/Duration'](sec=i, nanosec=0))
        for i in range(3)]
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    msg = T['trajectory_msgs/msg/JointTrajectory'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                               nanosec=nsec),
                                        frame_id=''),
        joint_names=list(NAMES), points=pts)
    return bytes(ts.serialize_cdr(msg, 'trajectory_msgs/msg/JointTrajectory'))


@pytest.fixture(scope='module')
def input_bag(tmp_path_factory) -> tuple:
    """(bag, state receive times ns, states, trajectory receive ns): 2 s of data."""
    bag = tmp_path_factory.mktemp('replay') / 'input'
    times, states = [], []
    traj_ns = T0_NS + 300_000_000
    rng = np.random.default_rng(8)
    with BagWriter(bag, 'mcap') as w:
        js = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        jt = w.add_topic('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory')
        for k in range(int(2 * STATE_HZ)):
            ts = T0_NS + int(k * 2e6) + int(rng.integers(0, 300_000))   # receive jitter
            if times and times[-1] < traj_ns <= ts:
                w.write(jt, traj_ns, _trajectory_cdr(traj_ns - 50_000_000))
            q, v = _state(k)
            w.write(js, ts, joint_state_cdr(NAMES, q, v, stamp_ns=ts))
            times.append(ts)
            states.append((q, v))
    return bag, np.array(times), states, traj_ns


def _messages(bag: Path) -> list:
    with Reader(bag) as r:
        return [(c.topic, ts, bytes(d)) for c, ts, d in r.messages()]


def test_replay_twice_gives_bit_identical_outputs(input_bag, tmp_path):
    bag = input_bag[0]
    a = replay_bag(bag, tmp_path / 'a', PdGravityStep(), rate_hz=200.0)
    b = replay_bag(bag, tmp_path / 'b', PdGravityStep(), rate_hz=200.0)
    assert a.joint_commands == b.joint_commands == a.steps > 350
    assert _messages(tmp_path / 'a') == _messages(tmp_path / 'b')
    # the storage files differ only in their own name (stored in the rosbag2 metadata record)
    file_a = (tmp_path / 'a' / 'a.mcap').read_bytes()
    assert file_a.replace(b'a.mcap', b'b.mcap') == (tmp_path / 'b' / 'b.mcap').read_bytes()
    print(f'replay: {a.bag_duration_s:.2f} s of bag in {a.wall_s:.3f} s '
          f'({a.realtime_factor:.1f}x real time)')


def test_replay_outputs_follow_the_tick_rule(input_bag, tmp_path):
    bag, times, states, traj_ns = input_bag
    rate_hz = 200.0
    replay_bag(bag, tmp_path / 'out', PdGravityStep(), rate_hz=rate_hz)
    ts = typestore()
    with Reader(tmp_path / 'out') as r:
        out = [(t, ts.deserialize_cdr(d, c.msgtype)) for c, t, d in r.messages()]
    base = times[0]
    traj_start_s = (traj_ns - 50_000_000 - base) * 1e-9
    for k, (t_ns, msg) in enumerate(out):
        assert t_ns == base + round(k * 1e9 / rate_hz)
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t_ns
        i = int(np.searchsorted(times, t_ns, side='right')) - 1   # latest state at or before
        q, v = states[i]
        t_s = (t_ns - base) * 1e-9
        if traj_ns <= t_ns:
            q_d = np.array([np.interp(t_s - traj_start_s, [0, 1, 2], [0.0, 0.5, 1.0]),
                            np.interp(t_s - traj_start_s, [0, 1, 2], [0.0, -0.25, -0.5])])
        else:
            q_d = q
        expect = KP * (q_d - q) - KD * v + MGL * np.cos(q)
        np.testing.assert_allclose(msg.effort, expect, rtol=0, atol=1e-12)
        assert list(msg.name) == list(NAMES) and msg.position.size == 0
    assert out[-1][0] <= times[-1]


def test_replay_steps_on_every_state_without_a_rate(input_bag, tmp_path):
    bag, times = input_bag[0], input_bag[1]
    res = replay_bag(bag, tmp_path / 'out', PdGravityStep(), rate_hz=None)
    assert res.steps == res.joint_commands == len(times)
    assert [t for _, t, _ in _messages(tmp_path / 'out')] == list(times)


def test_replay_without_joint_states_is_a_typed_error(input_bag, tmp_path):
    with pytest.raises(TopicNotFoundError, match='joint_states'):
        replay_bag(input_bag[0], tmp_path / 'out', PdGravityStep(),
                   topics=ReplayTopics(joint_states='/arm/joint_states'))
    assert not (tmp_path / 'out').exists()


def test_replay_rejects_states_with_wrong_joint_names(tmp_path):
    bag = tmp_path / 'bad'
    with BagWriter(bag, 'mcap') as w:
        js = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        w.write(js, T0_NS, joint_state_cdr(('j1', 'j2'), [0.0, 0.0], [0.0, 0.0], stamp_ns=T0_NS))
        w.write(js, T0_NS + 2_000_000, joint_state_cdr(('j1', 'x'), [0.0, 0.0], [0.0, 0.0]))
    ctrl = PdGravityStep()
    res = replay_bag(bag, tmp_path / 'out', ctrl, rate_hz=None)
    assert res.rejected == 1 and ctrl.rejected[0][0] == 'state'
    assert 'unknown joint names' in ctrl.rejected[0][1]


def test_controller_from_config_loads_the_robot_through_exo_description():
    ctrl, rate_hz = controller_from_config({'robot': 'rehab4', 'controller': {'rate_hz': 250.0}})
    assert ctrl.loop.robot is load_robot('rehab4') and rate_hz == 250.0
    assert ctrl.allocator is None
    with pytest.raises(ModelError, match='no_such_arm'):
        controller_from_config({'robot': 'no_such_arm'})
    with pytest.raises(BagError, match='unknown replay configuration keys'):
        controller_from_config({'robot': 'rehab4', 'gains': {}})


@pytest.mark.parametrize('law', ['pd_gravity', 'computed_torque'])
def test_bag_replay_command_through_the_suite_controller_is_deterministic(tmp_path, law):
    """cable4 + allocator: joint_command and cable_command twice, bit-identical."""
    robot = load_robot('cable4')
    names = tuple(robot.joint_names)
    T = typestore().types
    bag = tmp_path / 'in'
    traj_ns = T0_NS + 100_000_000
    q_goal = np.full(robot.nq, 0.2)
    pts = [T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=q_goal * s, velocities=np.empty(0), accelerations=np.empty(0),
        effort=np.empty(0), time_from_start=T['builtin_interfaces/msg/Duration'](sec=i, nanosec=0))
        for i, s in enumerate((0.0, 1.0))]
    sec, nsec = divmod(traj_ns, 1_000_000_000)
    traj = T['trajectory_msgs/msg/JointTrajectory'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                               nanosec=nsec),
                                        frame_id=''), joint_names=list(names), points=pts)
    with BagWriter(bag, 'mcap') as w:
        js = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        jt = w.add_topic('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory')
        for k in range(500):
            t = T0_NS + k * 2_000_000
            if k == 50:
                w.write(jt, traj_ns, bytes(typestore().serialize_cdr(
                    traj, 'trajectory_msgs/msg/JointTrajectory')))
            q = q_goal * min(1.0, k / 500) + 0.01 * np.sin(np.arange(1, robot.nq + 1) * k / 50)
            w.write(js, t, joint_state_cdr(names, q, np.full(robot.nq, 0.05), stamp_ns=t))
    config = tmp_path / 'replay.yaml'
    config.write_text(yaml.safe_dump({'robot': 'cable4', 'controller': {'law': law},
                                      'allocator': {'method': 'min_norm'}}))
    exe = find_executable('exo_controller', 'bag_replay')
    outs = []
    for name in ('a', 'b'):
        if law == 'pd_gravity':   # through the command
            run = subprocess.run([str(exe), str(bag), str(tmp_path / name), '-c', str(config)],
                                 capture_output=True, text=True, timeout=120)
            assert run.returncode == 0, run.stderr
            print(run.stdout)
        else:                     # through the Python API
            ctrl, rate_hz = controller_from_config(yaml.safe_load(config.read_text()))
            replay_bag(bag, tmp_path / name, ctrl, rate_hz=rate_hz)
        outs.append(_messages(tmp_path / name))
    topics = {t for t, _, _ in outs[0]}
    assert topics == {'/joint_command', '/cable_command'}
    assert outs[0] == outs[1] and len(outs[0]) > 300


def test_the_replayed_allocator_gets_the_measured_velocity_as_the_node_does():
    """cable_allocator passes qd to allocate (the safety method's reaction map depends on it);
    the replay adapter must too, or replay and node disagree."""
    from exo_controller.tension import TensionAllocator
    from exo_msgs_py.conversions import JointStateArrays
    ctrl, _ = controller_from_config({'robot': 'cable4', 'controller': {'law': 'pd_gravity'},
                                      'allocator': {'method': 'safety'}})
    robot = ctrl.loop.robot
    q = np.array(robot.inverse_kinematics([-0.4731, -0.1698, 0.2536]))
    qd = np.array([0.4, -0.3, 0.5, 0.6])
    seen = []
    real = ctrl.allocator.allocate
    ctrl.allocator.allocate = lambda q_, tau, qd=None, qdd=None: (seen.append(qd),
                                                                   real(q_, tau, qd, qdd))[1]
    ctrl.on_joint_state(JointStateArrays(tuple(robot.joint_names), q, qd, None, 0), 0.0)
    out = ctrl.step(0.0)
    assert out is not None and out.cable_tension_n is not None
    np.testing.assert_array_equal(seen[-1], qd)
    fresh = TensionAllocator(robot, method='safety')
    direct = fresh.allocate(q, np.asarray(out.effort), qd=qd).tensions_n
    np.testing.assert_allclose(out.cable_tension_n, direct, atol=1e-9)


def test_replay_leaves_the_garbage_collector_as_it_found_it(input_bag, tmp_path):
    """replay_bag freezes the objects that exist before it and unfreezes them after, also when
    the controller raises; it does nothing when the collector is off or objects are frozen."""
    import gc
    bag = input_bag[0]
    assert gc.isenabled() and gc.get_freeze_count() == 0
    replay_bag(bag, tmp_path / 'a', PdGravityStep(), rate_hz=200.0)
    assert gc.isenabled() and gc.get_freeze_count() == 0

    class Failing(PdGravityStep):
        def step(self, t_s):
            assert gc.get_freeze_count() > 0
            raise RuntimeError('controller failed')
    with pytest.raises(RuntimeError, match='controller failed'):
        replay_bag(bag, tmp_path / 'b', Failing(), rate_hz=200.0)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.disable()
    try:
        replay_bag(bag, tmp_path / 'c', PdGravityStep(), rate_hz=200.0)
        assert not gc.isenabled() and gc.get_freeze_count() == 0
    finally:
        gc.enable()
    gc.freeze()
    frozen = gc.get_freeze_count()
    try:
        replay_bag(bag, tmp_path / 'd', PdGravityStep(), rate_hz=200.0)
        assert gc.get_freeze_count() > frozen // 2      # still frozen (some died meanwhile)
    finally:
        gc.unfreeze()
