"""ZD path tracking with the potential-energy row (paper 000, Eqs. 5-8) on industrial6."""
import numpy as np
import pytest

from exo_planner.errors import PlannerInputError
from exo_planner.metrics import pevi
from exo_planner.paths import CirclePath
from exo_planner.plan import PlanStatus
from exo_planner.zd import ZDOptions, ZeroingDynamics, bounded_min_norm, min_norm

exo_description = pytest.importorskip('exo_description')

THETA0 = np.array([1.2 * np.pi / 8, 1.2 * np.pi / 6, 0.0, 1.2 * np.pi / 3, -1.2 * np.pi / 6,
                   1.2 * np.pi / 4])   # paper 000, Sec. 4.1
PAPER_TABLE2 = {'xy': (44.63, 9.69, 0.02, 0.01), 'xz': (83.22, 7.68, 0.06, 0.01)}
OFFSET = np.array([0.002, -0.001, 0.001])   # start 2.4 mm off the circle, so ZD must converge


@pytest.fixture(scope='module')
def robot():
    return exo_description.load_robot('industrial6')


@pytest.fixture(scope='module')
def zd(robot):
    return ZeroingDynamics(robot, ZDOptions(gamma=100.0, rate_hz=1000.0))


def test_task_quantities_agree_with_the_robot_api_and_finite_differences(robot, zd):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        r, J, U, g = zd.task(q)
        np.testing.assert_allclose(r, robot.end_point(q), atol=1e-12)
        np.testing.assert_allclose(J, robot.end_point_jacobian(q), atol=1e-12)
        assert U == pytest.approx(robot.potential_energy(q), abs=1e-12)
        np.testing.assert_allclose(g, robot.gravity_torque(q), atol=1e-10)
        h = 1e-6
        eye = np.eye(robot.nq)
        fd_g = [(zd.potential_energy(q + h * e) - zd.potential_energy(q - h * e)) / (2 * h)
                for e in eye]
        fd_J = np.array([(zd.end_point(q + h * e) - zd.end_point(q - h * e)) / (2 * h)
                         for e in eye]).T
        np.testing.assert_allclose(g, fd_g, atol=1e-6)       # dU/dq row of A
        np.testing.assert_allclose(J, fd_J, atol=1e-8)


def test_bounded_min_norm_is_the_pseudo_inverse_solution_when_no_bound_binds():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 6))
    b = rng.normal(size=4)
    x, met = bounded_min_norm(A, b, np.full(6, -1e3), np.full(6, 1e3))
    assert met
    np.testing.assert_allclose(x, np.linalg.pinv(A) @ b, atol=1e-12)


def test_min_norm_matches_the_pseudo_inverse_also_for_rank_deficient_rows():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(4, 6))
    A[3] = A[0] + A[1]                      # rank 3, e.g. a PE gradient in the span of J
    b = rng.normal(size=4)
    np.testing.assert_allclose(min_norm(A, b), np.linalg.pinv(A) @ b, atol=1e-10)
    b = A @ rng.normal(size=6)              # consistent right-hand side
    x = min_norm(A, b)
    np.testing.assert_allclose(A @ x, b, atol=1e-10)
    np.testing.assert_allclose(x, np.linalg.pinv(A) @ b, atol=1e-10)


def test_bounded_min_norm_keeps_the_bounds_and_meets_the_rows_with_the_spare_joints():
    rng = np.random.default_rng(1)
    for _ in range(50):
        A = rng.normal(size=(3, 6))
        b = rng.normal(size=3)
        free = np.linalg.pinv(A) @ b
        lo, hi = -0.6 * np.abs(free).max() * np.ones(6), 0.6 * np.abs(free).max() * np.ones(6)
        x, met = bounded_min_norm(A, b, lo, hi)
        assert np.all(x >= lo - 1e-15) and np.all(x <= hi + 1e-15)
        if met:
            np.testing.assert_allclose(A @ x, b, atol=1e-9)
    x, met = bounded_min_norm(np.eye(2, 3), np.array([5.0, 0.0]), -np.ones(3), np.ones(3))
    assert not met and np.all(np.abs(x) <= 1.0)


@pytest.mark.parametrize('plane', ['xy', 'xz'])
def test_circle_end_point_error_after_the_first_second_is_below_1e_10_m(zd, plane):
    path = CirclePath.through(zd.end_point(THETA0) + OFFSET, 0.10, plane, period_s=10.0,
                              duration_s=10.0)
    plan = zd.plan(THETA0, path)
    assert plan.status is PlanStatus.OK, plan.message
    assert plan.times_s[1] == pytest.approx(1e-3)                        # 1 kHz output
    err = np.linalg.norm(plan.end_points - path.position(plan.times_s), axis=1)
    assert err[0] == pytest.approx(np.linalg.norm(OFFSET))
    after = err[plan.times_s >= 1.0]
    print(f'\n{plane}: max end-point error after 1 s = {after.max():.3e} m (paper: about 1e-10 m)')
    assert after.max() <= 1e-10
    # the potential energy is held at U(theta0) while the circle is tracked
    energy = np.array([zd.potential_energy(q) for q in plan.positions])
    assert np.ptp(energy[plan.times_s >= 1.0]) < 1e-8


def _random_starts(robot, zd, plane, count, seed=2024):
    """Starts theta0 + U(-0.5, 0.5) rad per joint (fixed seed, inside the limits) from which the
    circle can be tracked with the PE row within the limits; others are redrawn."""
    rng = np.random.default_rng(seed)
    starts = []
    while len(starts) < count:
        q = np.clip(THETA0 + rng.uniform(-0.5, 0.5, robot.nq), robot.lower, robot.upper)
        path = CirclePath.through(zd.end_point(q), 0.10, plane, 10.0, duration_s=10.0)
        with_pe = zd.plan(q, path)
        if with_pe.status is PlanStatus.OK:
            starts.append((q, [with_pe, zd.with_options(pe_constraint=False).plan(q, path)]))
    return starts


@pytest.mark.parametrize('plane', ['xy', 'xz'])
def test_pevi_with_the_potential_energy_row_is_at_least_99_9_percent_lower(robot, zd, plane):
    fast = zd.with_options(rate_hz=50.0, substeps=1, pe_constraint=True)  # RK4 at 50 Hz
    path = CirclePath.through(fast.end_point(THETA0), 0.10, plane, 10.0, duration_s=10.0)
    first = [fast.with_options(pe_constraint=pe).plan(THETA0, path) for pe in (True, False)]
    runs = [(THETA0, first)] + _random_starts(robot, fast, plane, 7)
    with_pe = np.array([pevi(p[0].times_s, [fast.potential_energy(q) for q in p[0].positions])
                        for _, p in runs])
    without = np.array([pevi(p[1].times_s, [fast.potential_energy(q) for q in p[1].positions])
                        for _, p in runs])
    np.testing.assert_allclose(with_pe, [p[0].metrics['pevi_js'] for _, p in runs], atol=1e-12)
    for _, (a, b) in runs:
        assert a.status is PlanStatus.OK and b.status is PlanStatus.OK
        assert a.metrics['max_tracking_error_after_1s_m'] < 1e-5
    reduction = 1.0 - with_pe.mean() / without.mean()
    p_wo, p_wo_sd, p_w, p_w_sd = PAPER_TABLE2[plane]
    print(f'\nPEVI [J s], {plane.upper()} plane, 8 starts: without PE row '
          f'{without.mean():.3f} +- {without.std():.3f} (paper {p_wo} +- {p_wo_sd}); with PE row '
          f'{with_pe.mean():.3e} +- {with_pe.std():.1e} (paper {p_w} +- {p_w_sd}); '
          f'reduction {100 * reduction:.6f} % (paper '
          f'{100 * (1 - p_w / p_wo):.2f} %)')
    assert without.min() > 0.01
    assert reduction >= 0.999


def test_power_sigmoid_and_sinh_reach_1e_6_m_sooner_than_linear(zd):
    path = CirclePath.through(zd.end_point(THETA0) + OFFSET, 0.10, 'xy', 10.0, duration_s=0.5)
    reach = {}
    for name in ('linear', 'power_sigmoid', 'sinh'):
        plan = zd.with_options(activation=name).plan(THETA0, path)
        assert plan.status is PlanStatus.OK, plan.message
        err = np.linalg.norm(plan.end_points - path.position(plan.times_s), axis=1)
        below = np.flatnonzero(err < 1e-6)
        assert below.size and np.all(err[below[0]:] < 1e-6)
        reach[name] = plan.times_s[below[0]]
    print(f'\ntime to 1e-6 m: {reach}')
    assert reach['power_sigmoid'] < reach['linear']
    assert reach['sinh'] < reach['linear']


def test_joint_limits_hold_and_a_path_that_needs_more_range_is_reported_limited(robot, zd):
    tight = zd.with_options(rate_hz=100.0, substeps=1).with_limits(THETA0 - 0.1, THETA0 + 0.1)
    path = CirclePath.through(tight.end_point(THETA0), 0.10, 'xy', 10.0, duration_s=10.0)
    plan = tight.plan(THETA0, path)
    assert plan.status is PlanStatus.LIMITED
    assert 'joint limits' in plan.message
    assert plan.duration_s < 10.0                                      # stopped where it failed
    assert np.all(plan.positions >= tight.lower - 1e-12)
    assert np.all(plan.positions <= tight.upper + 1e-12)


def test_a_limit_that_binds_is_held_and_the_redundancy_still_tracks_the_path(robot, zd):
    base = zd.with_options(rate_hz=100.0, substeps=1)
    path = CirclePath.through(base.end_point(THETA0), 0.10, 'xz', 10.0, duration_s=10.0)
    free = base.plan(THETA0, path)
    travel = free.positions.max(axis=0) - THETA0
    j = int(np.argmax(travel))
    upper = robot.upper.copy()
    upper[j] = THETA0[j] + 0.5 * travel[j]
    limited = base.with_limits(upper=upper)
    plan = limited.plan(THETA0, path)
    assert plan.status in (PlanStatus.OK, PlanStatus.PE_RELAXED), plan.message
    assert plan.positions[:, j].max() <= limited.upper[j] + 1e-12
    assert plan.positions[:, j].max() > limited.upper[j] - 0.05          # the limit did bind
    assert plan.metrics['max_tracking_error_m'] < 1e-6


def test_bad_start_is_rejected_with_the_field_named(robot, zd):
    path = CirclePath.through([0.3, 0.0, 0.0], 0.1)
    with pytest.raises(PlannerInputError, match='non-finite'):
        zd.plan(np.full(6, np.nan), path)
    with pytest.raises(PlannerInputError, match='robot.nq'):
        zd.plan(np.zeros(5), path)
    q = THETA0.copy()
    q[2] = robot.upper[2] + 0.1
    with pytest.raises(PlannerInputError, match=r'q0\[2\].*joint limits'):
        zd.plan(q, path)
