"""The joint controller: its per-cycle logic (JointControlLoop) and the node over DDS."""
import math
import time

import numpy as np
import pytest

from exo_description import load_robot
from exo_msgs_py.conversions import Level
from exo_controller.joint_control import (GoalInput, JointControlLoop, Mode, RejectedInput,
                                          StateInput, TrajectoryInput, load_loop_params)
from exo_controller.reference import JointTrajectoryReference
from exo_controller.vsdh import PlaneConstraint

RATE = 100.0
DT = 1.0 / RATE


@pytest.fixture(scope='module')
def rehab4():
    return load_robot('rehab4')


def make_loop(robot, **kw):
    """The loop on an ideal plant: no loop delay to compensate, gains as configured."""
    kw.setdefault('rate_hz', RATE)
    kw.setdefault('law', 'computed_torque')
    kw.setdefault('delay_compensation', False)
    kw.setdefault('delay_budget_s', 0.0)
    return JointControlLoop(robot, load_loop_params(robot.name, **kw))


def q_mid(robot):
    return np.deg2rad([-30.0, 40.0, 10.0, 60.0])


def test_no_state_publishes_nothing_with_an_error(rehab4):
    loop = make_loop(rehab4)
    cmd, st = loop.step(0.0)
    assert cmd is None and st[0].level == Level.ERROR
    cmd, st = loop.step(DT, StateInput([np.nan] * 4, [0.0] * 4, DT))
    assert cmd is None and st[0].level == Level.ERROR and 'not finite' in st[0].message


def test_without_reference_it_holds_with_gravity_and_ramps_in(rehab4):
    loop = make_loop(rehab4, htf_steps=10)
    q = q_mid(rehab4)
    outs = []
    for k in range(15):
        cmd, st = loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))
        assert cmd.mode is Mode.HOLD and st[0].level == Level.OK
        outs.append(cmd.effort)
    g = rehab4.gravity_torque(q)
    np.testing.assert_allclose(outs[-1], g, atol=1e-12)
    ramp = np.array(outs) * np.sign(g)
    assert np.all(np.diff(ramp, axis=0) >= -1e-12)               # monotonic ramp in from 0
    assert np.max(np.abs(outs[0])) < np.max(np.abs(g)) / 10


def test_stale_state_holds_within_timeout_plus_one_cycle(rehab4):
    loop = make_loop(rehab4, command_timeout_s=0.2)
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0, 5.0], [q, q + 0.3], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    t, first_hold = 0.0, None
    for k in range(1, 60):
        t = k * DT
        state = StateInput(q, np.zeros(4), t) if t <= 0.1 + 1e-9 else None   # states stop at 0.1 s
        cmd, st = loop.step(t, state)
        if cmd.mode is Mode.HOLD:
            first_hold = t
            assert st[0].level == Level.ERROR and 'stale joint state' in st[0].message
            break
        assert st[0].level <= Level.WARN
    assert first_hold is not None and first_hold <= 0.1 + 0.2 + DT + 1e-9
    cmd, st = loop.step(t + DT, StateInput(q, np.zeros(4), t + DT))        # fresh again: resumes
    assert cmd.mode is Mode.TRACK and st[0].level == Level.OK


def test_malformed_and_stale_references_put_it_into_hold(rehab4):
    loop = make_loop(rehab4, command_timeout_s=0.2)
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0, 5.0], [q, q + 0.3], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    cmd, st = loop.step(DT, StateInput(q, np.zeros(4), DT))
    assert cmd.mode is Mode.TRACK
    cmd, st = loop.step(2 * DT, StateInput(q, np.zeros(4), 2 * DT),
                        RejectedInput('reference', 'joint_names: unknown joint names', 2 * DT))
    assert cmd.mode is Mode.HOLD and st[0].level == Level.ERROR and 'rejected' in st[0].message
    # a valid one brings it back; one whose start lies 1 s in the past is stale
    loop.step(3 * DT, StateInput(q, np.zeros(4), 3 * DT), TrajectoryInput(traj, 3 * DT, 3 * DT))
    assert loop.mode is Mode.TRACK
    cmd, st = loop.step(4 * DT, StateInput(q, np.zeros(4), 4 * DT),
                        TrajectoryInput(traj, 4 * DT - 1.0, 4 * DT))
    assert cmd.mode is Mode.HOLD and 'stale trajectory' in st[0].message
    wrong = JointTrajectoryReference([0.0, 1.0], [q, q], joint_names=('a', 'b', 'c', 'd'))
    cmd, st = loop.step(5 * DT, StateInput(q, np.zeros(4), 5 * DT), TrajectoryInput(wrong, 5 * DT, 5 * DT))
    assert cmd.mode is Mode.HOLD and 'joint names' in st[0].message
    held = cmd.effort
    for k in range(6, 30):                                     # hold is steady, finite
        cmd, st = loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))
        assert np.all(np.isfinite(cmd.effort))
    np.testing.assert_allclose(cmd.effort, rehab4.gravity_torque(q), atol=1e-9)
    assert np.all(np.isfinite(held))


def test_streaming_reference_timeout(rehab4):
    loop = make_loop(rehab4, reference_timeout_s=0.1)
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0, 5.0], [q, q], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    modes = [loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))[0].mode for k in range(1, 20)]
    k_hold = modes.index(Mode.HOLD) + 1
    assert 0.1 < k_hold * DT <= 0.1 + DT + 1e-9


def test_efforts_are_clamped_with_a_warning(rehab4):
    loop = make_loop(rehab4, ct_kp=(1e5,) * 4, htf_steps=0)
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0], [q + 0.5])
    cmd, st = loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    assert np.all(np.abs(cmd.effort) <= rehab4.effort_limit)
    assert np.any(np.abs(cmd.effort) == rehab4.effort_limit)
    assert st[0].level == Level.WARN and 'clamped' in st[0].message


def test_trajectory_end_holds_its_last_point(rehab4):
    loop = make_loop(rehab4)
    q = q_mid(rehab4)
    q_end = q + np.array([0.1, -0.1, 0.05, 0.2])
    traj = JointTrajectoryReference([0.0, 0.2], [q, q_end], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    for k in range(15):                                       # past the end (and the ramp-in)
        t = 1.0 + k * DT
        cmd, st = loop.step(t, StateInput(q_end, np.zeros(4), t))
    assert cmd.mode is Mode.TRACK and st[0].level == Level.OK
    np.testing.assert_allclose(cmd.effort, rehab4.gravity_torque(q_end), atol=1e-9)


def test_vsdh_goal_point_through_the_loop_at_1khz(rehab4):
    """Paper 001 Sec. 4.1 through JointControlLoop (HTF on), plant by RK4 at 1 kHz."""
    from cable4_motion import rk4
    loop = make_loop(rehab4, law='vsdh', rate_hz=1000.0)
    q0 = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    x_d = np.array([0.4989, 0.0887, -0.3229])
    q, v = q0.copy(), np.zeros(4)
    plane = PlaneConstraint(rehab4.end_point(q0), x_d)
    dist, peak = [], 0.0
    for k in range(5000):
        t = k * 1e-3
        cmd, st = loop.step(t, StateInput(q, v, t), GoalInput(x_d, t) if k == 0 else None)
        peak = max(peak, float(np.max(np.abs(cmd.effort) / rehab4.effort_limit)))
        q, v = rk4(rehab4, q, v, cmd.effort, 1e-3)
        dist.append(plane.distance(rehab4.end_point(q)))
    err = np.linalg.norm(rehab4.end_point(q) - x_d)
    print(f'loop at 1 kHz: final error {1e3 * err:.3f} mm, max |plane distance| '
          f'{np.max(np.abs(dist)):.2e} m (HTF ramp-in included), peak |tau|/limit {peak:.2f}')
    assert err <= 1e-3 and st[0].level == Level.OK
    # the plane term decays at plane_omega 60 rad/s (the node loop's 0.3 * 200 Hz, not 0.3 *
    # 1 kHz): about 1e-6 m here, against 1e-10 m in continuous time
    assert np.max(np.abs(dist)) <= 5e-6


# --- the node, over DDS ----------------------------------------------------------------------

def _diag_statuses(received):
    from exo_msgs_py.conversions import diagnostic_array_to_statuses
    out = []
    for msg in received:
        out += [s for s in diagnostic_array_to_statuses(msg) if s.name == 'joint_controller']
    return out


@pytest.mark.ros
def test_node_tracks_and_holds_on_malformed_stale_reference_and_stale_state(ros, rehab4):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    from exo_msgs_py import qos, topics
    from exo_msgs_py.conversions import arrays_to_joint_state, arrays_to_trajectory

    timeout_s, rate = 0.5, 50.0
    ros.start('exo_controller', 'joint_controller',
              params={'robot': 'rehab4', 'law': 'computed_torque', 'rate_hz': rate,
                      'command_timeout': timeout_s})
    node = ros.node
    names = list(rehab4.joint_names)
    q = q_mid(rehab4)
    state_pub = node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
    traj_pub = node.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY, qos.PLAN)
    now_ns = lambda: node.get_clock().now().nanoseconds
    timer = node.create_timer(0.02, lambda: state_pub.publish(
        arrays_to_joint_state(names, q, np.zeros(4), stamp_ns=now_ns())))
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    cmds = ros.subscribe(JointState, topics.JOINT_COMMAND, qos.COMMAND)

    def wait_status(pred, what):
        def cond():
            return next((s for s in reversed(_diag_statuses(diags)) if pred(s)), None)
        status = ros.wait_for(cond, 30.0, what)
        diags.clear()
        return status

    wait_status(lambda s: s.values.get('mode') == 'hold' and s.level == Level.OK,
                'hold without a reference')
    ros.wait_for(lambda: len(cmds) > 0, 30.0, 'a joint command')

    def good_trajectory():
        return arrays_to_trajectory(names, [0.0, 5.0], [q, q + 0.05], np.zeros((2, 4)),
                                    stamp_ns=now_ns())
    traj_pub.publish(good_trajectory())
    wait_status(lambda s: s.values.get('mode') == 'track' and s.level == Level.OK, 'tracking')

    t0 = time.monotonic()
    bad = arrays_to_trajectory(['a', 'b', 'c', 'd'], [0.0, 1.0], [q, q], stamp_ns=now_ns())
    traj_pub.publish(bad)
    st = wait_status(lambda s: s.level == Level.ERROR and s.values.get('mode') == 'hold',
                     'hold after a malformed reference')
    print(f'malformed reference -> hold seen after {time.monotonic() - t0:.3f} s: {st.message}')
    assert 'rejected' in st.message and 'unknown joint names' in st.message

    traj_pub.publish(good_trajectory())
    wait_status(lambda s: s.values.get('mode') == 'track' and s.level == Level.OK, 'tracking again')
    t0 = time.monotonic()
    stale = arrays_to_trajectory(names, [0.0, 10.0], [q, q + 0.05], np.zeros((2, 4)),
                                 stamp_ns=now_ns() - 5_000_000_000)
    traj_pub.publish(stale)
    st = wait_status(lambda s: s.level == Level.ERROR and 'stale trajectory' in s.message,
                     'hold after a stale reference')
    print(f'stale reference -> hold seen after {time.monotonic() - t0:.3f} s: {st.message}')
    assert st.values.get('mode') == 'hold'

    traj_pub.publish(good_trajectory())
    wait_status(lambda s: s.values.get('mode') == 'track' and s.level == Level.OK, 'tracking again')
    nan_state = arrays_to_joint_state(names, q, np.zeros(4), stamp_ns=now_ns())
    nan_state.velocity[1] = math.nan
    timer.cancel()
    t0 = time.monotonic()
    state_pub.publish(nan_state)
    st = wait_status(lambda s: s.level == Level.ERROR and s.values.get('mode') == 'hold',
                     'hold after a non-finite state')
    print(f'non-finite state -> hold seen after {time.monotonic() - t0:.3f} s: {st.message}')
    assert 'not finite' in st.message
    timer.reset()
    wait_status(lambda s: s.values.get('mode') == 'track' and s.level == Level.OK, 'resumed')
    timer.cancel()
    t0 = time.monotonic()
    st = wait_status(lambda s: s.level == Level.ERROR and 'stale joint state' in s.message,
                     'hold after the states stopped')
    print(f'states stopped -> hold seen after {time.monotonic() - t0:.3f} s '
          f'(command_timeout {timeout_s} s + one cycle {1 / rate} s)')

    efforts = np.array([m.effort for m in cmds])
    assert efforts.shape[1] == 4 and np.all(np.isfinite(efforts))
    assert np.all(np.abs(efforts) <= rehab4.effort_limit)
    assert all(list(m.name) == names for m in cmds)


@pytest.mark.ros
def test_node_position_law_and_vsdh_goal_point(ros, rehab4):
    """Two arms by namespace: law position streams position+velocity; vsdh takes goal_point."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    from exo_msgs_py import qos, topics
    from exo_msgs_py.conversions import (array_to_point_stamped, arrays_to_joint_state,
                                         arrays_to_trajectory)
    from geometry_msgs.msg import PointStamped

    ros.start('exo_controller', 'joint_controller', ros_args=('-r', '__ns:=/pos'),
              params={'robot': 'rehab4', 'law': 'position', 'rate_hz': 100.0,
                      'stream_rate_hz': 20.0})
    ros.start('exo_controller', 'joint_controller', ros_args=('-r', '__ns:=/vsdh'),
              params={'robot': 'rehab4', 'law': 'vsdh', 'rate_hz': 100.0})
    node = ros.node
    names = list(rehab4.joint_names)
    q = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    now_ns = lambda: node.get_clock().now().nanoseconds
    pubs = [node.create_publisher(JointState, f'/{ns}/{topics.JOINT_STATES}', qos.STATE)
            for ns in ('pos', 'vsdh')]
    node.create_timer(0.02, lambda: [p.publish(arrays_to_joint_state(
        names, q, np.zeros(4), stamp_ns=now_ns())) for p in pubs])
    pos_cmds = ros.subscribe(JointState, f'/pos/{topics.JOINT_COMMAND}', qos.COMMAND)
    vsdh_cmds = ros.subscribe(JointState, f'/vsdh/{topics.JOINT_COMMAND}', qos.COMMAND)
    vsdh_diag = ros.subscribe(DiagnosticArray, f'/vsdh/{topics.DIAGNOSTICS}', qos.DIAGNOSTICS)
    traj_pub = node.create_publisher(JointTrajectory, f'/pos/{topics.JOINT_TRAJECTORY}', qos.PLAN)
    goal_pub = node.create_publisher(PointStamped, f'/vsdh/{topics.GOAL_POINT}', qos.GOAL)
    ros.wait_for(lambda: pos_cmds and vsdh_cmds, 30.0, 'commands from both nodes')
    q_end = q + 0.1
    traj_pub.publish(arrays_to_trajectory(names, [0.0, 0.5], [q, q_end], np.zeros((2, 4)),
                                          stamp_ns=now_ns()))
    ros.wait_for(lambda: np.allclose(pos_cmds[-1].position, q_end), 30.0, 'the streamed end point')
    last = pos_cmds[-1]
    assert len(last.effort) == 0 and len(last.velocity) == 4
    x_d = np.array([0.4989, 0.0887, -0.3229])
    goal_pub.publish(array_to_point_stamped(x_d, stamp_ns=now_ns()))

    def tracking():
        return any(s.values.get('mode') == 'track' and 'goal_error_m' in s.values
                   for s in _diag_statuses(vsdh_diag))
    ros.wait_for(tracking, 30.0, 'vsdh tracking the goal point')
    g = rehab4.gravity_torque(q)
    ros.wait_for(lambda: np.linalg.norm(np.array(vsdh_cmds[-1].effort) - g) > 1.0, 30.0,
                 'the VSDH spring torque (ramped in by HTF)')
    efforts = np.array([m.effort for m in vsdh_cmds])
    assert efforts.shape[1] == 4 and np.all(np.abs(efforts) <= rehab4.effort_limit)


@pytest.mark.ros
def test_node_vsdh_rejects_goals_off_base_link_or_unreachable_and_holds(ros, rehab4):
    """goal_point in another frame, or out of reach: ERROR logged and in diagnostics, hold."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from exo_msgs_py import qos, topics
    from exo_msgs_py.conversions import array_to_point_stamped, arrays_to_joint_state
    from geometry_msgs.msg import PointStamped

    proc = ros.start('exo_controller', 'joint_controller',
                     params={'robot': 'rehab4', 'law': 'vsdh', 'rate_hz': 100.0})
    node = ros.node
    names = list(rehab4.joint_names)
    q = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    g = rehab4.gravity_torque(q)
    now_ns = lambda: node.get_clock().now().nanoseconds
    state_pub = node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
    node.create_timer(0.02, lambda: state_pub.publish(
        arrays_to_joint_state(names, q, np.zeros(4), stamp_ns=now_ns())))
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    cmds = ros.subscribe(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    goal_pub = node.create_publisher(PointStamped, topics.GOAL_POINT, qos.GOAL)

    def wait_status(pred, what):
        return ros.wait_for(lambda: next((s for s in reversed(_diag_statuses(diags))
                                          if pred(s)), None), 30.0, what)

    def holding_on_error(s):
        return s.level == Level.ERROR and s.values.get('mode') == 'hold'

    def send(point, frame_id, pred, what):
        diags.clear()
        goal_pub.publish(array_to_point_stamped(point, frame_id=frame_id, stamp_ns=now_ns()))
        return wait_status(pred, what)

    ros.wait_for(lambda: goal_pub.get_subscription_count() > 0, 30.0, 'the goal subscription')
    wait_status(lambda s: s.values.get('mode') == 'hold' and s.level == Level.OK,
                'hold without a reference')
    x_d = np.array([0.4989, 0.0887, -0.3229])

    st = send(x_d, 'world', holding_on_error, 'a goal in frame world rejected')
    assert "'world'" in st.message and 'base_link' in st.message, st.message
    st = send([2.0, 0.0, 0.0], 'base_link', holding_on_error, 'an unreachable goal rejected')
    assert 'not reachable' in st.message, st.message
    ros.wait_for(lambda: np.allclose(cmds[-1].effort, g, atol=1e-6), 30.0,
                 'the hold (gravity torque at the measured q) after rejected goals')

    send(x_d, '', lambda s: s.values.get('mode') == 'track' and s.level == Level.OK,
         'an empty frame_id taken as base_link: tracking')
    ros.wait_for(lambda: np.linalg.norm(np.array(cmds[-1].effort) - g) > 1.0, 30.0,
                 'the VSDH spring torque')

    st = send(x_d + [0.0, 0.0, 0.02], 'map', holding_on_error,
              'a goal in frame map while tracking: rejected, hold')
    assert "'map'" in st.message, st.message
    # the hold latches the (delay-predicted) posture of the switch: gravity torque plus a small
    # hold-spring term, far from the VSDH spring torque above
    ros.wait_for(lambda: np.linalg.norm(np.array(cmds[-1].effort) - g) < 0.5, 30.0,
                 'the hold at the measured q: the previous goal is dropped')
    print(f'hold torque - g after the rejected goal: {np.array(cmds[-1].effort) - g} N m')

    log = ros.wait_for(lambda: (lambda t: t if t.count('rejected goal_point') >= 3 else None)(
        proc.log()), 30.0, 'three ERROR lines for the rejected goals')
    assert log.count('goal_point accepted') == 1, log
    assert "frame 'world'" in log and 'not reachable' in log and "frame 'map'" in log


def test_vsdh_follows_a_moving_target_from_a_trajectory(rehab4):
    """x_d(t) = end point of the reference sample; the plane from the start and final points (500 Hz)."""
    from cable4_motion import poly4_reference, rk4
    dt = 2e-3
    loop = make_loop(rehab4, law='vsdh', rate_hz=1.0 / dt)
    q0 = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    q_inf = np.deg2rad([-60.0, 100.0, -20.0, 45.0])
    ref = poly4_reference(q0, q_inf, duration_s=2.0)
    x_end = rehab4.end_point(q_inf)
    plane = PlaneConstraint(rehab4.end_point(q0), x_end)
    q, v = q0.copy(), np.zeros(4)
    lag, dist = [], []
    for k in range(int(6.0 / dt)):
        t = k * dt
        cmd, st = loop.step(t, StateInput(q, v, t), TrajectoryInput(ref, 0.0, 0.0) if k == 0 else None)
        q, v = rk4(rehab4, q, v, cmd.effort, dt)
        lag.append(np.linalg.norm(rehab4.end_point(q) - rehab4.end_point(ref.sample(t + dt).q)))
        dist.append(plane.distance(rehab4.end_point(q)))
    print(f'moving target: max lag {1e3 * max(lag):.1f} mm, final error {1e3 * lag[-1]:.3f} mm, '
          f'max |plane distance| {np.max(np.abs(dist)):.2e} m')
    assert lag[-1] <= 1e-3 and st[0].level == Level.OK
    assert np.max(np.abs(dist)) <= 1e-5


def test_vsd_stage_in_the_loop_softens_only_the_joints_switched_on(rehab4):
    loop = make_loop(rehab4, htf_steps=0, vsd_enabled=(True, False, False, False),
                     ct_kp=(100.0,) * 4, ct_ki=(0.0,) * 4)   # no integral: a constant demand
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0], [q + 0.05])
    first, _ = loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    cmd = first
    for k in range(1, 500):                     # arm held still: the demand stays constant
        cmd, _ = loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))
    demand = load_loop_params('rehab4')
    law_tau = loop.tracker.step(0.0, q, np.zeros(4), q + 0.05)
    assert first.effort[1:] == pytest.approx(law_tau[1:])          # passed through
    np.testing.assert_allclose(cmd.effort, law_tau, rtol=1e-3)     # softened joint settles
    assert demand.vsd_k_s == 10.0


def test_a_non_finite_law_torque_never_reaches_the_output(rehab4):
    loop = make_loop(rehab4, htf_steps=0)
    q = q_mid(rehab4)
    traj = JointTrajectoryReference([0.0, 5.0], [q, q], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    loop.tracker.step = lambda *a, **k: np.full(4, np.nan)
    cmd, st = loop.step(DT, StateInput(q, np.zeros(4), DT))
    assert cmd.mode is Mode.HOLD and st[0].level == Level.ERROR
    np.testing.assert_allclose(cmd.effort, rehab4.gravity_torque(q), atol=1e-9)
    cmd, st = loop.step(2 * DT, StateInput(q, np.zeros(4), 2 * DT))
    assert cmd.mode is Mode.HOLD and st[0].level == Level.ERROR and np.all(np.isfinite(cmd.effort))


@pytest.mark.parametrize('robot_name', ['rehab4', 'cable4', 'industrial6'])
def test_every_robot_default_file_builds_every_law(robot_name):
    robot = load_robot(robot_name)
    q = (robot.lower + robot.upper) / 2
    for law in ('vsdh', 'pd_gravity', 'computed_torque', 'position'):
        loop = JointControlLoop(robot, load_loop_params(robot_name, law=law))
        cmd, st = loop.step(0.0, StateInput(q, np.zeros(robot.nq), 0.0))
        assert st[0].level == Level.OK and cmd.mode is Mode.HOLD


def test_bad_parameters_raise_typed_errors(rehab4):
    from exo_controller.errors import ControllerInputError
    with pytest.raises(ControllerInputError, match='law='):
        make_loop(rehab4, law='impedance')
    with pytest.raises(ControllerInputError, match='pd_gravity.kp has 3 values'):
        make_loop(rehab4, law='pd_gravity', pd_kp=(1.0, 2.0, 3.0))
    with pytest.raises(ControllerInputError, match='rate_hz'):
        make_loop(rehab4, rate_hz=0.0)
    with pytest.raises(ControllerInputError, match="unknown joint controller parameter 'gain'"):
        from exo_controller.joint_control import LoopParams
        LoopParams.from_mapping({'gain': 1.0})


def test_trajectory_input_maps_the_header_stamp_onto_the_loop_clock(rehab4):
    from exo_msgs_py.conversions import TrajectoryArrays
    arr = TrajectoryArrays(joint_names=tuple(rehab4.joint_names), times_s=np.array([0.0, 1.0]),
                           positions=np.zeros((2, 4)), stamp_ns=1_000_000_000_500)
    ref = TrajectoryInput.from_arrays(arr, received_s=10.0, clock_offset_s=-990.0)
    assert ref.start_s == pytest.approx(1000.0000005 - 990.0)
    assert TrajectoryInput.from_arrays(replace_stamp(arr, 0), received_s=10.0).start_s == 10.0


def replace_stamp(arr, stamp_ns):
    from dataclasses import replace
    return replace(arr, stamp_ns=stamp_ns)


def _first_line(log: str, *needles: str) -> int:
    """Index of the first log line holding every needle (-1: none)."""
    return next((i for i, line in enumerate(log.splitlines())
                 if all(n in line for n in needles)), -1)


@pytest.mark.ros
def test_node_start_up_waits_for_the_first_state_with_info_then_errors(ros, rehab4):
    """No joint state yet: INFO 'waiting' for state_wait_s, then one ERROR; diagnostics ERROR."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from exo_msgs_py import qos, topics
    from exo_msgs_py.conversions import arrays_to_joint_state

    wait_s = 3.0
    proc = ros.start('exo_controller', 'joint_controller',
                     params={'robot': 'rehab4', 'law': 'computed_torque', 'rate_hz': 50.0,
                             'state_wait_s': wait_s})
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    st = ros.wait_for(lambda: next(iter(_diag_statuses(diags)), None), 30.0, 'diagnostics')
    assert st.level == Level.ERROR and st.message.startswith('no valid joint state'), st.message
    log = ros.wait_for(lambda: (lambda t: t if 'no joint state on joint_states for' in t
                                else None)(proc.log()), 30.0, 'the ERROR after state_wait_s')
    info = _first_line(log, '[INFO]', 'waiting for the first joint state')
    error = _first_line(log, '[ERROR]')
    assert 0 <= info < error, log
    line = log.splitlines()[error]
    assert 'no joint state on joint_states for' in line, line
    assert float(line.split(' for ')[1].split(' s ')[0]) >= wait_s, line
    assert log.count('[ERROR]') == 1, log

    state_pub = ros.node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
    q = q_mid(rehab4)
    ros.node.create_timer(0.02, lambda: state_pub.publish(arrays_to_joint_state(
        list(rehab4.joint_names), q, np.zeros(4),
        stamp_ns=ros.node.get_clock().now().nanoseconds)))
    ros.wait_for(lambda: any(s.level == Level.OK and s.values.get('mode') == 'hold'
                             for s in _diag_statuses(diags)), 30.0, 'hold once states arrive')


@pytest.mark.ros
def test_node_refuses_a_negative_state_wait(ros):
    proc = ros.start('exo_controller', 'joint_controller',
                     params={'robot': 'rehab4', 'state_wait_s': -1.0})
    proc.expect_exit = True
    assert proc.proc.wait(60) == 2
    assert 'state_wait_s=-1.0 must be >= 0' in proc.log()


# -- runtime tuning -----------------------------------------------------------------------------
def _tracking_loop(robot, **kw):
    loop = make_loop(robot, law='pd_gravity', **kw)
    q = q_mid(robot)
    traj = JointTrajectoryReference([0.0, 0.3], [q, q + 0.1], np.zeros((2, 4)))
    loop.step(0.0, StateInput(q, np.zeros(4), 0.0), TrajectoryInput(traj, 0.0, 0.0))
    for k in range(1, 40):
        cmd, _ = loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))
    return loop, q, cmd


def test_retune_takes_new_gains_without_a_torque_step(rehab4):
    from dataclasses import replace
    loop, q, before = _tracking_loop(rehab4)
    stiffer = replace(loop.params, pd_kp=tuple(2.0 * k for k in loop.params.pd_kp))
    assert loop.retune(stiffer) == ['pd_kp']
    outs = [loop.step(k * DT, StateInput(q, np.zeros(4), k * DT))[0].effort for k in range(40, 60)]
    reference, _, target = _tracking_loop(rehab4, pd_kp=stiffer.pd_kp)
    target = reference.step(40 * DT, StateInput(q, np.zeros(4), 40 * DT))[0].effort
    steps = np.abs(np.diff(np.vstack([before.effort, *outs]), axis=0)).max(axis=1)
    print(f'largest torque change per cycle after the retune {steps.max():.3f} N m; '
          f'old -> new law {np.abs(target - before.effort).max():.3f} N m')
    assert np.abs(target - before.effort).max() > 1.0          # the gain matters here
    assert steps.max() < 0.5 * np.abs(target - before.effort).max()   # ramped, not stepped
    np.testing.assert_allclose(outs[-1], target, atol=0.05)    # the new gains are in force


def test_retune_rejects_a_bad_value_or_a_structural_field_and_keeps_the_old(rehab4):
    from dataclasses import replace
    from exo_controller.errors import ControllerInputError
    loop, _, _ = _tracking_loop(rehab4)
    old = loop.params
    with pytest.raises(ControllerInputError, match='kd'):
        loop.retune(replace(old, pd_kd=(-1.0, 6.0, 3.0, 3.0)))
    with pytest.raises(ControllerInputError, match='law is read-only at runtime'):
        loop.retune(replace(old, law='vsdh'))
    with pytest.raises(ControllerInputError, match='rate_hz is read-only'):
        loop.retune(replace(old, rate_hz=500.0))
    assert loop.params is old and loop.tracker.kd.tolist() == list(old.pd_kd)


@pytest.mark.ros
def test_node_gain_set_at_runtime_is_checked_and_applied(ros, rehab4):
    """What `ros2 param set /joint_controller pd_gravity.kp ...` does: the SetParameters service."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    ros.start('exo_controller', 'joint_controller',
              params={'robot': 'rehab4', 'law': 'pd_gravity'}, name='joint_controller')

    def set_param(name, value):
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value) \
            if isinstance(value, list) else ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                           string_value=value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        return ros.call_service(SetParameters, '/joint_controller/set_parameters', req).results[0]

    def get_param(name):
        req = GetParameters.Request(names=[name])
        return ros.call_service(GetParameters, '/joint_controller/get_parameters', req).values[0]

    ok = set_param('pd_gravity.kp', [50.0, 50.0, 25.0, 25.0])
    assert ok.successful, ok.reason
    assert list(get_param('pd_gravity.kp').double_array_value) == [50.0, 50.0, 25.0, 25.0]
    bad = set_param('pd_gravity.kd', [-1.0, 6.0, 3.0, 3.0])
    print('rejected:', bad.reason)
    assert not bad.successful and 'kd' in bad.reason
    assert list(get_param('pd_gravity.kd').double_array_value) == [6.0, 6.0, 3.0, 3.0]
    fixed = set_param('law', 'vsdh')
    print('read-only:', fixed.reason)
    assert not fixed.successful and 'read-only' in fixed.reason
    assert get_param('law').string_value == 'pd_gravity'
    log = ros.processes[0].log()
    assert 'retuned at runtime: pd_gravity.kp=' in log and 'parameter change rejected' in log
