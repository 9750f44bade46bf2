"""The model API against independent oracles: the papers' formulas, finite differences, pinocchio
identities, and typed errors on bad input."""
import math

import numpy as np
import pinocchio as pin
import pytest

from exo_description import ModelError, load_robot, robot_names
from exo_msgs_py.errors import ExoError

ROBOTS = ('cable4', 'industrial6', 'rehab4')


def random_q(robot, rng, n=20):
    return rng.uniform(robot.lower, robot.upper, size=(n, robot.nq))


# --- reference implementations of the papers' formulas ------------------------------------------

def rehab4_eq11(q, l1=0.30):
    s, c = np.sin(q), np.cos(q)
    return np.array([l1 * s[1], -l1 * c[1] * c[0], -l1 * c[1] * s[0]])


def rehab4_eq12(q, l1=0.30, l2=0.35):
    s, c = np.sin(q), np.cos(q)
    return np.array([
        (l1 + l2 * c[3]) * s[1] + l2 * s[3] * c[2] * c[1],
        -(l1 + l2 * c[3]) * c[1] * c[0] + l2 * s[3] * c[2] * s[1] * c[0] - l2 * s[3] * s[2] * s[0],
        -(l1 + l2 * c[3]) * c[1] * s[0] + l2 * s[3] * c[2] * s[1] * s[0] + l2 * s[3] * s[2] * c[0],
    ])


def _t_alpha_minus(theta, d=0.0):
    """The matrix of paper 000 Eq. 1 for alpha = -pi/2 (T(theta1), T(theta2), T(theta3))."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0, -s, 0], [s, 0, c, 0], [0, -1, 0, d], [0, 0, 0, 1.0]])


def _t_alpha_plus(theta, d=0.0):
    """The matrix for alpha = +pi/2 (T(theta5) as printed; T(theta4) per Table 1)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, d], [0, 0, 0, 1.0]])


def t4_as_printed(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0, -s, 0], [s, 0, c, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])


def industrial6_eq1(q):
    """Paper 000 Eq. 1, T(theta1)...T(theta6), with T(theta4) for alpha4 = +pi/2 (Table 1)."""
    t6 = q[5] + math.pi / 2
    c6, s6 = math.cos(t6), math.sin(t6)
    m6 = np.array([[c6, -s6, 0, 0.1 * c6], [s6, c6, 0, 0.1 * s6], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    return (_t_alpha_minus(q[0]) @ _t_alpha_minus(q[1] - math.pi / 2)
            @ _t_alpha_minus(q[2] - math.pi / 2, 0.3109) @ _t_alpha_plus(q[3])
            @ _t_alpha_plus(q[4] + math.pi / 2, 0.2635) @ m6)


def industrial6_paper_u(q, m=(3.0, 2.0, 1.0), lc=(0.10, 0.08, 0.04), g=9.81):
    """Paper 000 Sec. 2.1 U, with the documented masses and + in front of the m3 term."""
    s, c = np.sin(q), np.cos(q)
    l1, l2 = 0.3109, 0.2635
    b = c[1] * s[2] * s[3] - s[1] * c[3]
    a = c[1] * s[2] * c[3] * s[4] + s[1] * s[3] * s[4] - c[1] * c[2] * c[4]
    return (-m[0] * g * lc[0] * s[1] + m[1] * g * (c[1] * s[2] * s[3] * lc[1] - s[1] * c[3] * lc[1]
                                                  - l1 * s[1])
            + m[2] * g * (lc[2] * s[5] * a + lc[2] * c[5] * b + l2 * b - l1 * s[1]))


# --- the papers ------------------------------------------------------------------------------

def test_robot_names_lists_the_three_robots():
    assert robot_names() == ROBOTS


def test_load_robot_caches_one_model_per_robot():
    assert load_robot('rehab4') is load_robot('rehab4')


def test_rehab4_end_point_is_eq12_and_elbow_is_eq11():
    robot = load_robot('rehab4')
    rng = np.random.default_rng(1)
    for q in rng.uniform(-math.pi, math.pi, size=(200, 4)):
        np.testing.assert_allclose(robot.end_point(q), rehab4_eq12(q), atol=1e-9, rtol=0)
        np.testing.assert_allclose(robot.elbow_point(q), rehab4_eq11(q), atol=1e-9, rtol=0)


@pytest.mark.parametrize('q_deg, printed', [
    ((-30, 20, 0, 60), (0.4473, -0.2968, 0.1713)),
    ((-60, 100, -20, 45), (0.4989, 0.0887, -0.3229)),
])
def test_rehab4_reproduces_the_points_printed_in_paper_001_section_4_1(q_deg, printed):
    robot = load_robot('rehab4')
    q = np.radians(q_deg)
    assert robot.within_limits(q)
    np.testing.assert_allclose(robot.end_point(q), printed, atol=2e-4, rtol=0)


def test_rehab4_masses_are_assumption_1():
    robot = load_robot('rehab4')
    rng = np.random.default_rng(2)
    for q in random_q(robot, rng):
        u = 9.81 * (4.0 * rehab4_eq11(q)[1] + 3.0 * rehab4_eq12(q)[1])
        assert robot.potential_energy(q) == pytest.approx(u, abs=1e-9)


def test_industrial6_end_point_is_the_product_of_the_six_matrices_of_eq1():
    robot = load_robot('industrial6')
    rng = np.random.default_rng(3)
    for q in rng.uniform(-math.pi, math.pi, size=(100, 6)):
        np.testing.assert_allclose(robot.end_point(q), industrial6_eq1(q)[:3, 3], atol=1e-12,
                                   rtol=0)


def test_industrial6_printed_t4_is_a_reflection_so_table_1_alpha4_is_used():
    # The extracted T(theta4) of Eq. 1 is not a rigid motion; Table 1's alpha4 = +pi/2 is.
    assert np.linalg.det(t4_as_printed(0.3)[:3, :3]) == pytest.approx(-1.0)
    assert np.linalg.det(_t_alpha_plus(0.3)[:3, :3]) == pytest.approx(1.0)


def test_industrial6_potential_energy_has_the_form_of_paper_000_u():
    robot = load_robot('industrial6')
    np.testing.assert_array_equal(robot.gravity, [0.0, 0.0, -9.81])
    rng = np.random.default_rng(4)
    for q in rng.uniform(-math.pi, math.pi, size=(50, 6)):
        assert robot.potential_energy(q) == pytest.approx(industrial6_paper_u(q), abs=1e-12)
    # first term: only theta2 moves link 1 vertically
    q = np.zeros(6)
    q[1] = 0.4
    assert robot.potential_energy(q) == pytest.approx(industrial6_paper_u(q), abs=1e-12)


def test_cable4_reaches_the_wrist_points_of_paper_002_section_5():
    robot = load_robot('cable4')
    for p in ((-0.4731, -0.1698, 0.2536), (-0.4321, -0.2044, 0.3156)):
        q = robot.inverse_kinematics(p)
        assert robot.within_limits(q)
        np.testing.assert_allclose(robot.end_point(q), p, atol=1e-9)


# --- properties for every robot ----------------------------------------------------------------

@pytest.mark.parametrize('name', ROBOTS)
def test_gravity_torque_is_the_gradient_of_potential_energy(name):
    robot = load_robot(name)
    rng = np.random.default_rng(5)
    h = 1e-6
    for q in random_q(robot, rng):
        fd = np.array([(robot.potential_energy(q + h * e) - robot.potential_energy(q - h * e))
                       / (2 * h) for e in np.eye(robot.nq)])
        np.testing.assert_allclose(robot.gravity_torque(q), fd, atol=1e-7, rtol=0)


@pytest.mark.parametrize('name', ROBOTS)
def test_mass_matrix_is_symmetric_positive_definite(name):
    robot = load_robot(name)
    rng = np.random.default_rng(6)
    corners = [robot.lower, robot.upper, np.zeros(robot.nq).clip(robot.lower, robot.upper)]
    for q in list(random_q(robot, rng)) + corners:
        m = robot.mass_matrix(q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 1e-6


@pytest.mark.parametrize('name', ROBOTS)
def test_inverse_dynamics_inverts_forward_dynamics(name):
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    for q in random_q(robot, rng):
        v = rng.normal(size=robot.nq)
        tau = rng.uniform(-robot.effort_limit, robot.effort_limit)
        a = robot.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(robot.inverse_dynamics(q, v, a), tau, atol=1e-9, rtol=1e-9)
        np.testing.assert_allclose(robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, v), tau,
                                   atol=1e-9, rtol=1e-9)


@pytest.mark.parametrize('name', ROBOTS)
def test_end_point_jacobian_equals_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(8)
    h = 1e-6
    for q in random_q(robot, rng):
        fd = np.column_stack([(robot.end_point(q + h * e) - robot.end_point(q - h * e)) / (2 * h)
                              for e in np.eye(robot.nq)])
        np.testing.assert_allclose(robot.end_point_jacobian(q), fd, atol=1e-8, rtol=0)


@pytest.mark.parametrize('name', ROBOTS)
def test_effort_limits_hold_gravity_everywhere_in_the_joint_ranges(name):
    robot = load_robot(name)
    rng = np.random.default_rng(9)
    worst = np.max([np.abs(robot.gravity_torque(q)) for q in random_q(robot, rng, 500)], axis=0)
    assert np.all(worst < 0.75 * robot.effort_limit), (worst, robot.effort_limit)
    assert np.all(robot.velocity_limit > 0)


@pytest.mark.parametrize('name', ROBOTS)
def test_results_do_not_alias_the_kinematics_cache(name):
    robot = load_robot(name)
    rng = np.random.default_rng(10)
    q1, q2 = random_q(robot, rng, 2)
    p1 = robot.end_point(q1)
    j1 = robot.end_point_jacobian(q1)
    p1[:] = 99.0
    j1[:] = 99.0
    fresh = robot.model.createData()
    pin.framesForwardKinematics(robot.model, fresh, q1)
    np.testing.assert_array_equal(robot.end_point(q1), fresh.oMf[robot.end_frame_id].translation)
    robot.end_point(q2)
    robot.mass_matrix(q1)
    np.testing.assert_array_equal(robot.end_point(q1), fresh.oMf[robot.end_frame_id].translation)
    assert not np.any(robot.end_point_jacobian(q1) == 99.0)


# --- bad input -------------------------------------------------------------------------------

def test_unknown_robot_is_a_model_error():
    with pytest.raises(ModelError, match='nonexistent'):
        load_robot('nonexistent')


@pytest.mark.parametrize('bad, match', [
    ([0.1, 0.2, 0.3], r'shape=\(3,\)'),
    ([0.1, float('nan'), 0.3, 0.4], 'not finite'),
    ([0.1, float('inf'), 0.3, 0.4], 'not finite'),
    (['a', 'b', 'c', 'd'], 'numeric'),
    ([[0.1, 0.2, 0.3, 0.4]], r'shape=\(1, 4\)'),
])
def test_bad_joint_vectors_raise_model_errors_naming_the_field(bad, match):
    robot = load_robot('rehab4')
    for call in (robot.end_point, robot.end_point_jacobian, robot.gravity_torque,
                 robot.potential_energy, robot.mass_matrix):
        with pytest.raises(ModelError, match=match):
            call(bad)
    with pytest.raises(ModelError, match='^v:'):
        robot.nonlinear_effects(np.zeros(4), bad)
    with pytest.raises(ModelError, match='^tau:'):
        robot.forward_dynamics(np.zeros(4), np.zeros(4), bad)


def test_model_error_is_an_exo_error_and_a_value_error():
    assert issubclass(ModelError, ExoError) and issubclass(ModelError, ValueError)


def test_elbow_and_cables_only_where_the_robot_has_them():
    robot = load_robot('industrial6')
    assert not robot.is_cable_driven and robot.cable_names == ()
    with pytest.raises(ModelError, match='elbow'):
        robot.elbow_point(np.zeros(6))
    with pytest.raises(ModelError, match='not cable-driven'):
        robot.cable_lengths(np.zeros(6))
    with pytest.raises(ModelError, match='not cable-driven'):
        robot.cable_jacobian(np.zeros(6))


def test_a_urdf_path_loads_with_the_given_gravity():
    builtin = load_robot('rehab4')
    other = load_robot(builtin.urdf_path, gravity=(0.0, -9.81, 0.0))
    assert other.joint_names == builtin.joint_names
    q = np.radians([-30, 20, 0, 60])
    np.testing.assert_array_equal(other.end_point(q), builtin.end_point(q))
    assert other.potential_energy(q) == pytest.approx(builtin.potential_energy(q), abs=1e-12)
    assert not other.is_cable_driven
    np.testing.assert_array_equal(load_robot(builtin.urdf_path).gravity, [0.0, 0.0, -9.81])


@pytest.mark.parametrize('kwargs, match', [
    ({'gravity': (0.0, float('nan'), 0.0)}, 'gravity'),
    ({'gravity': (0.0, 9.81)}, 'gravity'),
    ({'anterior': (0.0, 0.0, 0.0)}, 'anterior'),
])
def test_bad_load_options_raise_model_errors(kwargs, match):
    with pytest.raises(ModelError, match=match):
        load_robot('rehab4', **kwargs)


def test_a_missing_or_broken_urdf_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match='missing.urdf'):
        load_robot(tmp_path / 'missing.urdf')
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">')
    with pytest.raises(ModelError, match='broken.urdf'):
        load_robot(broken)


def test_a_robot_may_be_shared_by_threads():
    import threading
    robot = load_robot('industrial6')
    rng = np.random.default_rng(11)
    qs = rng.uniform(robot.lower, robot.upper, size=(4, 6))
    expected = [industrial6_eq1(q)[:3, 3] for q in qs]
    errors = []

    def work(k):
        for _ in range(300):
            if not np.allclose(robot.end_point(qs[k]), expected[k], atol=1e-12):
                errors.append(k)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


@pytest.mark.parametrize('name', ROBOTS)
def test_limits_and_gravity_are_read_only(name):
    robot = load_robot(name)
    for arr in (robot.lower, robot.upper, robot.velocity_limit, robot.effort_limit,
                robot.gravity, robot.tension_max):
        with pytest.raises(ValueError):
            arr[...] = 0.0


def test_frame_helpers_agree_with_the_end_point_and_elbow():
    robot = load_robot('cable4')
    q = np.array([0.5, 0.3, -0.2, 1.0])
    links = robot.link_positions(q)
    np.testing.assert_array_equal(links['end_point'], robot.end_point(q))
    np.testing.assert_array_equal(links['elbow'], robot.elbow_point(q))
    np.testing.assert_array_equal(robot.frame_position(q, 'end_point'), robot.end_point(q))
    np.testing.assert_array_equal(robot.frame_jacobian(q, 'end_point')[:3],
                                  robot.end_point_jacobian(q))
    with pytest.raises(ModelError, match='tibia'):
        robot.frame_position(q, 'tibia')


def _former_mass_matrix(robot, q):
    """Robot.mass_matrix as it was before the flat-index copy: crba's upper triangle mirrored."""
    m = pin.crba(robot.model, robot.model.createData(), q)
    n = robot.nq
    return (np.where(np.tri(n, k=-1, dtype=bool), 0.0, m)
            + np.where(np.tri(n, dtype=bool), 0.0, m).T)


@pytest.mark.parametrize('name', ROBOTS)
def test_dynamics_match_the_former_implementation_bit_for_bit(name):
    robot = load_robot(name)
    rng = np.random.default_rng(40)
    span = robot.upper - robot.lower
    qs = rng.uniform(robot.lower - 0.2 * span, robot.upper + 0.2 * span, size=(2000, robot.nq))
    qs[:3] = [robot.lower, robot.upper, np.zeros(robot.nq)]
    fresh = robot.model.createData()
    for q in qs:
        q_before = q.copy()
        m = robot.mass_matrix(q)
        np.testing.assert_array_equal(m, _former_mass_matrix(robot, q))
        np.testing.assert_array_equal(m, m.T)
        np.testing.assert_array_equal(robot.gravity_torque(q),
                                      pin.computeGeneralizedGravity(robot.model, fresh, q))
        np.testing.assert_array_equal(q, q_before)


@pytest.mark.parametrize('name', ROBOTS)
def test_dynamics_results_are_fresh_arrays(name):
    robot = load_robot(name)
    q = 0.5 * (robot.lower + robot.upper)
    g, m = robot.gravity_torque(q), robot.mass_matrix(q)
    expected_g, expected_m = g.copy(), m.copy()
    g[:] = 99.0
    m[:] = 99.0
    np.testing.assert_array_equal(robot.gravity_torque(q), expected_g)
    np.testing.assert_array_equal(robot.mass_matrix(q), expected_m)


@pytest.mark.parametrize('bad, match', [
    (np.array([0.1, 0.2, 0.3]), r'^q: arr.shape=\(3,\) but cable4 needs \(4,\)'),
    (np.array([0.1, np.nan, 0.3, 0.4]), r'^q: not finite'),
    (np.array([0.1, np.inf, 0.3, 0.4]), r'^q: not finite'),
    (np.array([np.inf, -np.inf, 0.3, 0.4]), r'^q: not finite'),
    (np.array([[0.1, 0.2, 0.3, 0.4]]), r'^q: arr.shape=\(1, 4\)'),
    (np.zeros(8)[::2] + np.array([0.0, np.nan, 0.0, 0.0]), r'^q: not finite'),
])
def test_bad_float_arrays_raise_model_errors_naming_the_field(bad, match):
    """ndarrays take the copy-free check: the same errors as lists."""
    robot = load_robot('cable4')
    for call in (robot.gravity_torque, robot.mass_matrix, robot.cable_jacobian,
                 robot.cable_lengths, robot.cable_lengths_and_jacobian, robot.end_point,
                 robot.potential_energy):
        with pytest.raises(ModelError, match=match):
            call(bad)
    with pytest.raises(ModelError, match=r'^v: not finite' if 'finite' in match else '^v:'):
        robot.nonlinear_effects(np.zeros(4), bad)


def test_huge_finite_joint_values_are_accepted():
    """Their sum overflows to inf; the check must still see finite values."""
    robot = load_robot('cable4')
    q = np.array([1e308, 1e308, 0.0, 0.0])
    robot.check_q(q)
    assert robot.gravity_torque(q).shape == (4,)
    assert np.array(robot.within_limits(q)).dtype == bool
    int_q = np.array([0, 1, 0, 1])
    np.testing.assert_array_equal(robot.gravity_torque(int_q), robot.gravity_torque(int_q * 1.0))
    np.testing.assert_array_equal(robot.cable_jacobian(int_q), robot.cable_jacobian([0, 1., 0, 1]))
    strided = np.zeros(8)
    strided[::2] = [0.1, 0.2, 0.3, 0.4]
    contiguous = np.array([0.1, 0.2, 0.3, 0.4])
    for call in (robot.gravity_torque, robot.mass_matrix, robot.cable_jacobian, robot.end_point):
        np.testing.assert_array_equal(call(strided[::2]), call(contiguous))
