"""The converters enforce the topic contract: one typed error per malformed-message kind."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo_msgs_py.conversions import (
    Level, Status, array_to_point_stamped, arrays_to_joint_state, arrays_to_path,
    arrays_to_trajectory, diagnostic_array_to_statuses, joint_state_to_arrays, ns_to_time,
    path_to_arrays, point_stamped_to_array, restamp_path, s_to_duration,
    statuses_to_diagnostic_array, time_to_ns, trajectory_to_arrays)
from exo_msgs_py.errors import ExoError, MessageError

NAMES = ('j1', 'j2', 'j3')


def js(names=NAMES, position=(0.1, 0.2, 0.3), velocity=(), effort=()):
    m = JointState()
    m.name = list(names)
    m.position = list(position)
    m.velocity = list(velocity)
    m.effort = list(effort)
    return m


def traj(times=(0.0, 0.5, 1.0), names=NAMES, positions=None, velocities=None):
    m = JointTrajectory()
    m.joint_names = list(names)
    for k, t in enumerate(times):
        p = JointTrajectoryPoint()
        p.positions = list(positions[k]) if positions is not None else [0.1 * k] * len(names)
        if velocities is not None and velocities[k] is not None:
            p.velocities = list(velocities[k])
        sec = math.floor(t)
        p.time_from_start = Duration(sec=int(sec), nanosec=int(round((t - sec) * 1e9)))
        m.points.append(p)
    return m


def path(stamps_ns=(0, 10**8, 2 * 10**8), points=None):
    m = Path()
    m.header.frame_id = 'base_link'
    for k, s in enumerate(stamps_ns):
        ps = PoseStamped()
        ps.header.stamp = ns_to_time(s)
        x, y, z = points[k] if points is not None else (0.1 * k, 0.0, 0.2)
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x, y, z
        ps.pose.orientation.w = 1.0
        m.poses.append(ps)
    return m


# --- malformed kinds: each raises MessageError (an ExoError and a ValueError) naming the problem

MALFORMED = [
    ('joint_state_missing_name', lambda: joint_state_to_arrays(js(names=('j1', 'j2'), position=(0, 0)), NAMES),
     r"name: missing joint names \['j3'\]"),
    ('joint_state_unknown_name', lambda: joint_state_to_arrays(js(names=('j1', 'j2', 'jx')), NAMES),
     r"name: unknown joint names \['jx'\]"),
    ('joint_state_duplicate_name', lambda: joint_state_to_arrays(js(names=('j1', 'j1', 'j2')), NAMES),
     r"name\[1\]: duplicate joint name 'j1'"),
    ('joint_state_empty_names', lambda: joint_state_to_arrays(js(names=(), position=()), NAMES),
     r'name: is empty'),
    ('joint_state_short_position', lambda: joint_state_to_arrays(js(position=(0.1, 0.2)), NAMES),
     r'position: has 2 values but 3 are required'),
    ('joint_state_long_velocity', lambda: joint_state_to_arrays(js(velocity=(0, 0, 0, 0)), NAMES),
     r'velocity: has 4 values but 3 are required'),
    ('joint_state_nan_position', lambda: joint_state_to_arrays(js(position=(0.1, float('nan'), 0.3)), NAMES),
     r'position\[1\]: nan is not finite'),
    ('joint_state_inf_effort', lambda: joint_state_to_arrays(js(effort=(0, float('inf'), 0)), NAMES, required=('effort',)),
     r'effort\[1\]: inf is not finite'),
    ('joint_state_required_field_empty', lambda: joint_state_to_arrays(js(), NAMES, required=('effort',)),
     r'effort: is empty but required'),
    ('trajectory_empty', lambda: trajectory_to_arrays(traj(times=()), NAMES),
     r'points: is empty'),
    ('trajectory_time_not_increasing', lambda: trajectory_to_arrays(traj(times=(0.0, 0.5, 0.5)), NAMES),
     r'points\[2\]\.time_from_start: 0\.5 s is not after the previous point'),
    ('trajectory_time_going_back', lambda: trajectory_to_arrays(traj(times=(0.0, 1.0, 0.2)), NAMES),
     r'points\[2\]\.time_from_start'),
    ('trajectory_wrong_point_length', lambda: trajectory_to_arrays(
        traj(times=(0.0, 1.0), positions=[(0, 0, 0), (0, 0)]), NAMES),
     r'points\[1\]\.positions: has 2 values but 3 are required'),
    ('trajectory_nan_position', lambda: trajectory_to_arrays(
        traj(times=(0.0, 1.0), positions=[(0, 0, 0), (0, float('nan'), 0)]), NAMES),
     r'points\[1\]\.positions\[1\]: nan is not finite'),
    ('trajectory_unknown_joint', lambda: trajectory_to_arrays(traj(names=('j1', 'j2', 'elbow')), NAMES),
     r"joint_names: unknown joint names \['elbow'\]"),
    ('trajectory_velocities_at_some_points', lambda: trajectory_to_arrays(
        traj(times=(0.0, 1.0), velocities=[(0, 0, 0), None]), NAMES),
     r'velocities: given at 1 of 2 points'),
    ('path_empty', lambda: path_to_arrays(path(stamps_ns=())), r'poses: is empty'),
    ('path_stamps_not_increasing', lambda: path_to_arrays(path(stamps_ns=(0, 10**8, 10**8))),
     r'poses\[2\]\.header\.stamp: 100000000 ns is not after the previous pose'),
    ('path_nan_point', lambda: path_to_arrays(path(points=[(0, 0, 0), (0, float('nan'), 0), (0, 0, 0)])),
     r'poses\[1\]\.pose\.position\[1\]: nan is not finite'),
    ('point_inf', lambda: point_stamped_to_array(_point(float('inf'))), r'point\[0\]: inf is not finite'),
    ('duration_negative', lambda: s_to_duration(-0.1), r'time_from_start: -0.1 s must be finite and >= 0'),
    ('diagnostics_bad_level', lambda: diagnostic_array_to_statuses(_diag_level(7)),
     r'status\[0\]\.level: 7 is not one of 0\.\.3'),
]


def _point(x):
    m = PointStamped()
    m.point.x = x
    return m


def _diag_level(level):
    m = DiagnosticArray()
    st = DiagnosticStatus()
    st.level = bytes([level])
    st.name = 'x'
    m.status.append(st)
    return m


@pytest.mark.parametrize('kind,call,match', MALFORMED, ids=[k for k, _, _ in MALFORMED])
def test_malformed_message_raises_typed_error_naming_the_problem(kind, call, match):
    with pytest.raises(MessageError, match=match) as info:
        call()
    assert isinstance(info.value, ExoError) and isinstance(info.value, ValueError)
    assert info.value.field and info.value.problem


def test_at_least_twelve_malformed_kinds_are_covered():
    assert len(MALFORMED) >= 12


def test_joint_state_permutation_is_reordered_by_name():
    m = js(names=('j3', 'j1', 'j2'), position=(3.0, 1.0, 2.0), velocity=(30.0, 10.0, 20.0))
    a = joint_state_to_arrays(m, NAMES)
    np.testing.assert_array_equal(a.position, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(a.velocity, [10.0, 20.0, 30.0])
    assert a.effort is None and a.names == NAMES


def test_joint_state_round_trip_keeps_values_and_stamp():
    m = arrays_to_joint_state(NAMES, position=[0.1, -0.2, 0.3], effort=[1, 2, 3],
                              stamp_ns=1_234_567_890_123)
    a = joint_state_to_arrays(m, NAMES, required=('position', 'effort'))
    np.testing.assert_array_equal(a.position, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(a.effort, [1.0, 2.0, 3.0])
    assert a.velocity is None and a.stamp_ns == 1_234_567_890_123


def test_builders_refuse_non_finite_values():
    with pytest.raises(MessageError, match=r'effort\[2\]'):
        arrays_to_joint_state(NAMES, effort=[0, 0, float('nan')])
    with pytest.raises(MessageError, match='positions'):
        arrays_to_trajectory(NAMES, [0.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(MessageError, match=r'point\[1\]'):
        array_to_point_stamped([0, float('nan'), 0])


def test_trajectory_round_trip_with_reordering():
    times = np.array([0.0, 0.001, 0.5, 2.25])
    pos = np.arange(12.0).reshape(4, 3)
    vel = -pos
    msg = arrays_to_trajectory(('j2', 'j1', 'j3'), times, pos, velocities=vel)
    a = trajectory_to_arrays(msg, NAMES)
    np.testing.assert_allclose(a.times_s, times, atol=1e-9)
    np.testing.assert_array_equal(a.positions, pos[:, [1, 0, 2]])
    np.testing.assert_array_equal(a.velocities, vel[:, [1, 0, 2]])
    assert a.accelerations is None


def test_path_round_trip_gives_times_after_first_stamp():
    times = np.array([0.0, 0.25, 1.0])
    pts = np.array([[0.1, 0.2, 0.3], [0.2, 0.2, 0.3], [0.3, 0.1, 0.0]])
    msg = arrays_to_path(times, pts, stamp_ns=5 * 10**9)
    a = path_to_arrays(msg)
    np.testing.assert_allclose(a.times_s, times, atol=1e-9)
    np.testing.assert_array_equal(a.positions, pts)
    assert a.stamp_ns == 5 * 10**9 and a.frame_id == 'base_link'


def test_restamping_a_path_moves_every_pose_with_its_header():
    times = np.array([0.0, 0.25, 1.0])
    pts = np.array([[0.1, 0.2, 0.3], [0.2, 0.2, 0.3], [0.3, 0.1, 0.0]])
    msg = restamp_path(arrays_to_path(times, pts), 7 * 10**9 + 5)
    a = path_to_arrays(msg)
    assert a.stamp_ns == 7 * 10**9 + 5
    assert [time_to_ns(p.header.stamp) for p in msg.poses] == [7 * 10**9 + 5, 7_250_000_005,
                                                               8 * 10**9 + 5]
    np.testing.assert_allclose(a.times_s, times, atol=1e-9)


def test_point_and_diagnostics_round_trip():
    np.testing.assert_array_equal(point_stamped_to_array(array_to_point_stamped([1, 2, 3])), [1, 2, 3])
    statuses = [Status('planner', Level.ERROR, 'goal unreachable', values={'distance_m': 1.5}),
                Status('bridge', Level.OK, 'enabled')]
    back = diagnostic_array_to_statuses(statuses_to_diagnostic_array(statuses))
    assert [s.level for s in back] == [Level.ERROR, Level.OK]
    assert back[0].values == {'distance_m': '1.5'} and back[0].message == 'goal unreachable'
