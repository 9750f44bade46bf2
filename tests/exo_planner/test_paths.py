"""Paths: positions, analytic derivatives against finite differences, stamps as times."""
import numpy as np
import pytest

from exo_planner.errors import PlannerInputError
from exo_planner.paths import CirclePath, LinePath, WaypointPath, plane_axes

T = np.linspace(0.0, 3.0, 301)


def _fd(path, t, h=1e-6):
    return (path.position(t + h) - path.position(t - h)) / (2 * h)


@pytest.mark.parametrize('plane', ['xy', 'xz', 'yz'])
def test_circle_stays_on_its_radius_in_its_plane_and_starts_at_the_given_point(plane):
    p0 = np.array([0.3, -0.2, 0.1])
    c = CirclePath.through(p0, 0.10, plane, period_s=4.0)
    pts = c.position(T)
    np.testing.assert_allclose(c.start_point, p0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(pts - c.centre, axis=1), 0.10, atol=1e-15)
    e1, e2 = plane_axes(plane)
    normal = np.cross(e1, e2)
    np.testing.assert_allclose((pts - c.centre) @ normal, 0.0, atol=1e-15)
    np.testing.assert_allclose(c.position(4.0), p0, atol=1e-14)      # one period


@pytest.mark.parametrize('path', [
    CirclePath.through([0.3, 0.0, 0.2], 0.1, 'xz', period_s=2.5, phase_rad=0.7),
    LinePath([0, 0, 0], [0.1, -0.2, 0.3], 2.0, 'quintic'),
    LinePath([0, 0, 0], [0.1, -0.2, 0.3], 2.0, 'sndf'),
    WaypointPath([0.0, 0.5, 1.2, 2.0], [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0.05]]),
])
def test_velocity_matches_finite_differences_of_position(path):
    t = np.linspace(0.05, 1.95, 97)
    np.testing.assert_allclose(path.velocity(t), _fd(path, t), atol=1e-7)


def test_line_starts_and_ends_at_rest_on_its_end_points():
    line = LinePath([0.1, 0.2, 0.3], [0.2, 0.0, 0.4], 1.5)
    np.testing.assert_allclose(line.position(0.0), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(line.position(1.5), [0.2, 0.0, 0.4], atol=1e-15)
    np.testing.assert_allclose(line.position(9.0), [0.2, 0.0, 0.4], atol=1e-15)
    np.testing.assert_allclose(line.velocity(np.array([0.0, 1.5, 3.0])), 0.0, atol=1e-15)


def test_waypoint_path_passes_its_waypoints_at_their_stamps_and_holds_the_last():
    times = np.array([0.0, 0.4, 1.0])
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.02, 0.0], [0.1, 0.0, 0.01]])
    path = WaypointPath(times, pts)
    np.testing.assert_allclose(path.position(times), pts, atol=1e-15)
    np.testing.assert_allclose(path.position(5.0), pts[-1], atol=1e-15)
    np.testing.assert_allclose(path.velocity(np.array([0.0, 1.0, 5.0])), 0.0, atol=1e-12)
    assert path.duration_s == 1.0


def test_bad_paths_are_rejected_with_the_field_named():
    with pytest.raises(PlannerInputError, match='radius_m'):
        CirclePath([0, 0, 0], -0.1)
    with pytest.raises(PlannerInputError, match='plane'):
        CirclePath([0, 0, 0], 0.1, 'xw')
    with pytest.raises(PlannerInputError, match='increase strictly'):
        WaypointPath([0.0, 1.0, 1.0], np.zeros((3, 3)))
    with pytest.raises(PlannerInputError, match='non-finite'):
        WaypointPath([0.0, 1.0], [[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(PlannerInputError, match='p1'):
        LinePath([0, 0, 0], [0, 0], 1.0)


def test_waypoint_path_from_message_arrays_uses_the_stamps_as_times():
    from exo_msgs_py.conversions import arrays_to_path, path_to_arrays
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0]])
    msg = arrays_to_path([0.0, 0.25, 1.0], pts, stamp_ns=7_000_000_000)
    path = WaypointPath.from_path_arrays(path_to_arrays(msg))
    np.testing.assert_allclose(path.times_s, [0.0, 0.25, 1.0])
    np.testing.assert_allclose(path.position(0.25), pts[1], atol=1e-15)
