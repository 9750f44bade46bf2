"""scale_lp.ScaleLP2D (the saturation LP of the allocator by the cable triples) against HiGHS
and against TensionSolver's Clarabel LP, on random and degenerate instances."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import linprog

from exo_controller.errors import ControllerInputError
from exo_controller.polygon_qp import feasible_tol
from exo_controller.scale_lp import ScaleLP2D, max_scale_2d
from exo_controller.tension import TensionAllocator, TensionSolver, bounded_least_squares

S_TOL = 1e-9          # |s - s_HiGHS| where the verdicts are clear
CLEAR = 1e-7          # feasible s-intervals this far from [0, 1] (either way) are clear verdicts


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def highs_interval(jac, base, extra, lo, hi):
    """(s_low, s_high) of the s in [-10, 10] with A T = base + s extra, lo <= T <= hi by two
    HiGHS LPs over (T, s); None when there is none."""
    m = jac.shape[1]
    ends = []
    for sign in (1.0, -1.0):
        cost = np.zeros(m + 1)
        cost[m] = sign
        res = linprog(cost, A_eq=np.hstack([jac, -extra[:, None]]), b_eq=base,
                      bounds=list(zip(lo, hi)) + [(-10.0, 10.0)], method='highs')
        assert res.status in (0, 2), res.message
        if res.status == 2:
            return None
        ends.append(float(res.x[m]))
    return ends[0], ends[1]


def compare(got, jac, base, extra, lo, hi):
    """Checks got (the scale or None) against HiGHS where the verdict does not hang on a
    tolerance (no end of the feasible s-interval within CLEAR of the other or of [0, 1]'s far
    end); returns the kind of instance, 'borderline' when unchecked."""
    ref = highs_interval(jac, base, extra, lo, hi)
    if ref is None:
        assert got is None
        return 'none'
    s_low, s_high = ref
    if abs(s_high) < CLEAR or abs(s_low - 1.0) < CLEAR or s_high - s_low < CLEAR:
        return 'borderline'
    if s_high < 0.0 or s_low > 1.0:
        assert got is None, (got, ref)
        return 'none'
    assert got is not None, ref
    assert got == pytest.approx(min(s_high, 1.0), abs=S_TOL), (got, ref)
    if s_low > 0.0:
        return 'base outside'
    return 'full' if s_high >= 1.0 else 'partial'


def random_bounds(rng, m):
    lo = rng.uniform(0.0, 5.0, m)
    return lo, lo + rng.uniform(1.0, 100.0, m)


def test_the_triples_give_highs_scale_on_2000_cable4_states(robot):
    rng = np.random.default_rng(40)
    lo, hi = robot.tension_min, robot.tension_max
    lp = ScaleLP2D(lo, hi, feasible_tol(hi))
    kinds = {}
    for k in range(2000):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=(0.3, 3.0, 30.0)[k % 3], size=robot.nq)
        sol = lp.solve(jac, np.array([g, extra]))
        assert sol is not None
        kind = compare(sol.scale, jac, g, extra, lo, hi)
        kinds[kind] = kinds.get(kind, 0) + 1
    assert kinds.get('partial', 0) >= 300 and kinds.get('full', 0) >= 300, kinds
    assert kinds.get('none', 0) >= 20 and kinds.get('base outside', 0) >= 20, kinds


@pytest.mark.parametrize('n', [1, 2, 3, 4, 5])
def test_the_triples_give_highs_scale_on_random_jacobians(n):
    rng = np.random.default_rng(41 + n)
    m = n + 2
    kinds = {}
    for _ in range(300):
        jac = rng.normal(size=(n, m))
        lo, hi = random_bounds(rng, m)
        t0 = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
        base, extra = jac @ t0, rng.normal(scale=rng.choice([1.0, 30.0]), size=n)
        sol = max_scale_2d(jac, base, extra, lo, hi)
        kind = compare(None if sol is None else sol.scale, jac, base, extra, lo, hi)
        kinds[kind] = kinds.get(kind, 0) + 1
    assert kinds.get('partial', 0) >= 25 and kinds.get('none', 0) >= 10, kinds


def _vertex_towards(jac, w, lo, hi):
    """The box corner T maximising w . A T (its image is on the zonotope's boundary)."""
    return np.where(jac.T @ w > 0.0, hi, lo)


def test_degenerate_scales_zero_one_and_base_outside():
    rng = np.random.default_rng(42)
    counts = {'zero': 0, 'one': 0, 'outside': 0, 'none': 0, 'no extra': 0}
    for _ in range(300):
        n = int(rng.integers(2, 6))
        jac = rng.normal(size=(n, n + 2))
        lo, hi = random_bounds(rng, n + 2)
        w = rng.normal(size=n)
        corner = jac @ _vertex_towards(jac, w, lo, hi)
        inner = jac @ rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
        # on the boundary, pushing outwards: s = 0
        sol = max_scale_2d(jac, corner, w, lo, hi)
        assert sol.scale == pytest.approx(0.0, abs=S_TOL)
        counts['zero'] += 1
        # from inside to exactly the boundary: s = 1
        sol = max_scale_2d(jac, inner, corner - inner, lo, hi)
        assert sol.scale == pytest.approx(1.0, abs=S_TOL)
        counts['one'] += 1
        # no extra demand: s = 1 and no binding triple
        sol = max_scale_2d(jac, inner, np.zeros(n), lo, hi)
        assert sol.scale == 1.0 and sol.multipliers_nm is None
        counts['no extra'] += 1
        # base outside, the middle of the ray inside: the top of the interval
        outside = corner + 2.0 * (corner - inner)
        extra = 2.0 * (inner - outside)
        sol = max_scale_2d(jac, outside, extra, lo, hi)
        kind = compare(None if sol is None else sol.scale, jac, outside, extra, lo, hi)
        assert kind in ('base outside', 'borderline'), kind
        counts['outside'] += kind == 'base outside'
        # base outside, moving further out: None
        sol = max_scale_2d(jac, outside, outside - inner, lo, hi)
        assert sol.scale is None
        counts['none'] += 1
    assert min(counts.values()) >= 250, counts


def test_ties_and_bounds_parallel_to_the_ray_on_integer_instances():
    """Small-integer A, bounds and torques: many triples tie at the optimum, many have
    nu . T_e = 0 exactly (a bound parallel to the ray), many bases sit on a bound."""
    rng = np.random.default_rng(43)
    kinds = {}
    for _ in range(1000):
        n = int(rng.integers(1, 4))
        m = n + 2
        jac = rng.integers(-1, 2, size=(n, m)).astype(float)
        if np.linalg.matrix_rank(jac) < n:
            continue
        lo = rng.integers(0, 3, m).astype(float)
        hi = lo + rng.integers(1, 4, m)
        base = jac @ rng.integers(0, 6, m).astype(float)
        extra = rng.integers(-3, 4, n).astype(float)
        sol = max_scale_2d(jac, base, extra, lo, hi)
        assert sol is not None
        kind = compare(sol.scale, jac, base, extra, lo, hi)
        kinds[kind] = kinds.get(kind, 0) + 1
    assert sum(kinds.values()) >= 700 and kinds.get('partial', 0) >= 50, kinds


def test_a_cable_fixed_by_the_jacobian_and_parallel_nullspace_rows():
    rng = np.random.default_rng(44)
    # cable 0 alone on joint 0: row 0 of N is zero, T_0 = tau_0 / a
    jac = np.array([[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 1.0, 1.0]])
    lo, hi = np.full(4, 1.0), np.full(4, 10.0)
    sol = max_scale_2d(jac, np.array([4.0, 6.0]), np.array([100.0, 0.0]), lo, hi)
    assert sol.scale == pytest.approx((20.0 - 4.0) / 100.0, abs=S_TOL)
    assert max_scale_2d(jac, np.array([40.0, 6.0]), np.array([100.0, 0.0]), lo, hi).scale \
        is None
    # rows 0 and 1 of every nullspace vector in the ratio 2 : 1
    for _ in range(200):
        m = int(rng.integers(4, 8))
        basis = rng.normal(size=(m, 2))
        basis[0] = 2.0 * basis[1]
        jac = null_space(basis.T).T                        # (m - 2, m), A N = 0
        lo, hi = random_bounds(rng, m)
        base = jac @ rng.uniform(lo, hi)
        extra = rng.normal(scale=20.0, size=m - 2)
        sol = max_scale_2d(jac, base, extra, lo, hi)
        compare(None if sol is None else sol.scale, jac, base, extra, lo, hi)


def test_rank_deficient_or_other_shapes_leave_it_to_the_general_lp():
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    singular = np.ones((4, 6))
    assert max_scale_2d(singular, np.zeros(4), np.ones(4), lo, hi) is None
    assert max_scale_2d(np.ones((3, 6)), np.zeros(3), np.ones(3), lo, hi) is None


def test_the_binding_triple_gives_a_supporting_hyperplane(robot):
    """At s < 1, w (A^T w = nu of the binding triple) supports the image of the box at
    tau_base + s tau_extra, w . tau_extra != 0, and A^T w is zero off the triple."""
    rng = np.random.default_rng(45)
    lo, hi = robot.tension_min, robot.tension_max
    lp = ScaleLP2D(lo, hi, feasible_tol(hi))
    checked = 0
    for _ in range(500):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        sol = lp.solve(jac, np.array([g, extra]))
        if sol.scale is None or not 1e-6 < sol.scale < 1.0:
            continue
        w = sol.multipliers_nm
        c = jac.T @ w
        others = [i for i in range(6) if i not in sol.binding]
        assert np.abs(c[others]).max() <= 1e-12 * np.abs(c).max()
        point = w @ (g + sol.scale * extra)
        top = np.maximum(c * lo, c * hi).sum()
        bottom = np.minimum(c * lo, c * hi).sum()
        scale = np.abs(c) @ hi
        assert min(abs(point - top), abs(point - bottom)) <= 1e-12 * scale
        assert abs(w @ extra) > 0.0
        checked += 1
    assert checked >= 200


def test_the_solver_uses_the_triples_and_agrees_with_its_clarabel_lp(robot):
    rng = np.random.default_rng(46)
    lo, hi = robot.tension_min, robot.tension_max
    exact = TensionSolver(robot.nq, 6, lo, hi)
    general = TensionSolver(robot.nq, 6, lo, hi, exact_2d=False)
    both = 0
    for _ in range(600):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        a, b = exact.max_scale(jac, g, extra), general.max_scale(jac, g, extra)
        kind = compare(a, jac, g, extra, lo, hi)
        if kind == 'borderline':
            continue
        assert (a is None) == (b is None)
        if a is not None:
            assert a == pytest.approx(b, abs=1e-7)
            both += 1
    assert both >= 300
    assert general._scale_exact is False and exact._scale_exact


def _distance(solver, jac, tau):
    """The certificate's lower bound on min ||A T - tau||_2 from the solver's last w."""
    w = solver._scale_dual
    c = jac.T @ w
    low, high = np.minimum(c * solver.t_min, c * solver.t_max).sum(), \
        np.maximum(c * solver.t_min, c * solver.t_max).sum()
    return max(low - w @ tau, w @ tau - high) / np.linalg.norm(w)


def test_the_certificate_agrees_with_clarabels_and_never_claims_a_reachable_torque(robot):
    rng = np.random.default_rng(47)
    lo, hi = robot.tension_min, robot.tension_max
    exact = TensionSolver(robot.nq, 6, lo, hi)
    general = TensionSolver(robot.nq, 6, lo, hi, exact_2d=False)
    threshold = 2.0 * np.sqrt(robot.nq) * exact.residual_tol_nm
    claimed = compared = 0
    for _ in range(400):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        s = exact.max_scale(jac, g, extra)
        if s is None or s >= 1.0:
            continue
        for beyond in (0.0, 1e-9, 1e-7, 1e-5, 1e-3, 0.1, 1.0):
            tau = g + (s + beyond) * extra
            exact.max_scale(jac, g, extra)
            verdict = exact.surely_infeasible(jac, tau)
            if verdict:
                claimed += 1
                t = bounded_least_squares(jac, tau, lo, hi)
                assert np.max(np.abs(jac @ np.clip(t, lo, hi) - tau)) > exact.residual_tol_nm
            distance = _distance(exact, jac, tau)
            general.max_scale(jac, g, extra)
            if (general._scale_dual is not None and np.any(general._scale_dual)
                    and not 0.5 * threshold < distance < 2.0 * threshold):
                assert general.surely_infeasible(jac, tau) == verdict
                compared += 1
    assert claimed >= 300 and compared >= 800, (claimed, compared)


def test_no_nan_and_typed_errors():
    solver = TensionSolver(4, 6, 5.0, 100.0)
    rng = np.random.default_rng(48)
    jac = rng.normal(scale=0.05, size=(4, 6))
    for scale in (0.0, 1e-300, 1e300):
        s = solver.max_scale(jac, np.zeros(4), np.full(4, scale))
        assert s is None or np.isfinite(s)
        assert isinstance(solver.surely_infeasible(jac, np.full(4, scale)), bool)
    with pytest.raises(ControllerInputError, match='jacobian'):
        solver.max_scale(np.full((4, 6), np.nan), np.zeros(4), np.zeros(4))
    with pytest.raises(ControllerInputError, match='jacobian.shape'):
        solver.max_scale(np.zeros((4, 5)), np.zeros(4), np.zeros(4))
    with pytest.raises(ControllerInputError, match='tau.shape'):
        solver.max_scale(jac, np.zeros(3), np.zeros(4))
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, np.zeros(4), [np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ControllerInputError, match='tau'):
        solver.surely_infeasible(jac, [np.inf, 0.0, 0.0, 0.0])
    with pytest.raises(ControllerInputError, match='jacobian'):
        solver.surely_infeasible(np.full((4, 6), np.inf), np.zeros(4))


def test_allocate_scales_the_demand_by_the_exact_fraction(robot):
    """The saturated allocation sends gravity + 0.999 s (tau - gravity) with s HiGHS's; with
    max_scale on Clarabel instead the tensions differ only by Clarabel's accuracy in s."""
    rng = np.random.default_rng(49)
    lo, hi = robot.tension_min, robot.tension_max
    alloc, via_clarabel = TensionAllocator(robot), TensionAllocator(robot)
    via_clarabel.solver._scale_exact = False
    saturated = 0
    for _ in range(600):
        q = rng.uniform(robot.lower, robot.upper)
        g = robot.gravity_torque(q)
        tau = g + rng.normal(scale=3.0, size=robot.nq)
        a, b = alloc.allocate(q, tau), via_clarabel.allocate(q, tau)
        assert np.all(np.isfinite(a.tensions_n))
        assert (a.feasible, a.status.split(' ')[0]) == (b.feasible, b.status.split(' ')[0])
        np.testing.assert_allclose(a.tensions_n, b.tensions_n, atol=1e-3)
        if a.status.startswith('scaled'):
            ref = highs_interval(robot.cable_jacobian(q), g, tau - g, lo, hi)
            assert a.scale == pytest.approx(0.999 * min(ref[1], 1.0), abs=S_TOL)
            saturated += 1
    assert saturated >= 200
