"""Tension allocation (paper 002, Eqs. 2-5 and 13) against an independent HiGHS LP oracle."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.errors import ControllerInputError
from exo_controller.tension import AllocationMethod, TensionAllocator, TensionSolver

BOUND_TOL = 1e-6
EQ_TOL = 1e-6
NOISE_NM = 0.95    # torque noise that makes about 20 % of the instances infeasible on cable4


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def oracle_feasible(jac, tau, lo, hi) -> bool:
    """Independent verdict: does A T = tau, lo <= T <= hi have a solution? (plain HiGHS LP)."""
    res = linprog(np.zeros(jac.shape[1]), A_eq=jac, b_eq=tau, bounds=list(zip(lo, hi)),
                  method='highs')
    assert res.status in (0, 2), res.message
    return res.status == 0


def random_instances(robot, count: int, seed: int):
    """(q, tau) pairs: tau = A(q) T + noise with T inside the bounds; the noise makes ~20 % infeasible."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(robot.lower, robot.upper)
        jac = robot.cable_jacobian(q)
        t = rng.uniform(robot.tension_min, robot.tension_max)
        yield q, jac, jac @ t + rng.normal(scale=NOISE_NM, size=robot.nq)


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_allocation_bounds_equation_and_verdicts_agree_with_highs_on_1000_instances(robot, method):
    alloc = TensionAllocator(robot, method)
    lo, hi = robot.tension_min, robot.tension_max
    infeasible = 0
    for q, jac, tau in random_instances(robot, 1000, seed=11):
        res = alloc.allocate(q, tau)
        t = res.tensions_n
        assert np.all(np.isfinite(t))
        assert np.all(t >= lo - BOUND_TOL) and np.all(t <= hi + BOUND_TOL)
        assert res.feasible == oracle_feasible(jac, tau, lo, hi), (q, tau, res)
        residual = np.max(np.abs(jac @ t - tau))
        assert res.residual_nm == pytest.approx(residual, abs=1e-12)
        if res.feasible:
            assert residual <= EQ_TOL
            assert res.margin_n >= -BOUND_TOL
        else:
            infeasible += 1
            assert residual > EQ_TOL
        assert res.method == method
    assert 120 <= infeasible <= 300, f'{infeasible} of 1000 infeasible; the test wants ~20 %'


def test_min_norm_is_the_least_norm_admissible_solution():
    rng = np.random.default_rng(2)
    solver = TensionSolver(4, 6, 5.0, 200.0, 'min_norm')
    checked = 0
    for _ in range(200):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = jac @ rng.uniform(5.0, 200.0, size=6)
        res = solver.solve(jac, tau)
        assert res.feasible
        # any other admissible T = T* + N m with small steps m must not have a smaller norm
        null = np.linalg.svd(jac)[2][4:].T
        for _ in range(20):
            other = res.tensions_n + null @ rng.normal(scale=1.0, size=2)
            if np.all(other >= 5.0) and np.all(other <= 200.0):
                assert np.linalg.norm(other) >= np.linalg.norm(res.tensions_n) - 1e-9
                checked += 1
    assert checked > 100


def test_min_sum_minimises_total_tension_like_an_lp_over_tensions():
    rng = np.random.default_rng(4)
    solver = TensionSolver(4, 6, 5.0, 200.0, 'min_sum')
    for _ in range(100):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = jac @ rng.uniform(5.0, 200.0, size=6)
        res = solver.solve(jac, tau)
        ref = linprog(np.ones(6), A_eq=jac, b_eq=tau, bounds=[(5.0, 200.0)] * 6, method='highs')
        assert res.feasible and ref.status == 0
        assert res.tensions_n.sum() == pytest.approx(ref.fun, abs=1e-6)


def test_infeasible_returns_bounded_least_squares_nearest_tensions():
    rng = np.random.default_rng(6)
    from scipy.optimize import lsq_linear
    solver = TensionSolver(4, 6, 5.0, 200.0, 'min_norm')
    for _ in range(50):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = rng.normal(scale=60.0, size=4)
        res = solver.solve(jac, tau)
        if res.feasible:
            continue
        ref = lsq_linear(jac, tau, bounds=(5.0, 200.0), method='trf', tol=1e-12)
        assert np.linalg.norm(jac @ res.tensions_n - tau) <= np.linalg.norm(jac @ ref.x - tau) + 1e-6
        assert 'infeasible' in res.status


@pytest.mark.parametrize('method', ['min_norm', 'safety'])
def test_infeasible_demand_keeps_gravity_and_the_largest_feasible_fraction_of_the_rest(robot,
                                                                                      method):
    """The saturated torque points the way the demand does: A T - g = s (tau - g), s maximal."""
    alloc = TensionAllocator(robot, method)
    lo, hi = robot.tension_min, robot.tension_max
    rng = np.random.default_rng(21)
    q_paper = np.array([1.05812, 0.632265, 0.809743, 0.488101])   # paper 002's start posture
    scaled = 0
    for _ in range(60):
        q = q_paper + rng.normal(scale=0.05, size=robot.nq)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        if not oracle_feasible(jac, g, lo, hi):
            continue
        extra = rng.normal(scale=3.0, size=robot.nq)
        res = alloc.allocate(q, g + extra)
        if res.feasible:
            assert res.scale == 1.0
            continue
        assert 'scaled to' in res.status and 0.0 <= res.scale < 1.0
        made = jac @ res.tensions_n - g
        np.testing.assert_allclose(made, res.scale * extra, atol=1e-6)
        assert np.all(res.tensions_n >= lo - BOUND_TOL) and np.all(res.tensions_n <= hi + BOUND_TOL)
        assert not oracle_feasible(jac, g + min(res.scale + 0.01, 1.0) * extra, lo, hi)
        scaled += 1
    print(f'{method}: {scaled} of 60 random demands saturated and scaled')
    assert scaled >= 10


def test_when_gravity_alone_is_infeasible_the_nearest_tensions_are_sent(robot):
    alloc = TensionAllocator(robot, 'min_norm', t_min=140.0, t_max=150.0)
    q = (robot.lower + robot.upper) / 2
    res = alloc.allocate(q, robot.gravity_torque(q))
    assert not res.feasible and res.scale == 1.0 and 'infeasible: bvls' in res.status
    assert np.all(res.tensions_n >= 140.0) and np.all(res.tensions_n <= 150.0)


def test_singular_jacobian_never_gives_nan_or_out_of_bounds():
    solver = TensionSolver(4, 6, 5.0, 100.0, 'min_norm')
    jac = np.zeros((4, 6))
    jac[0] = [0.05, -0.05, 0.0, 0.0, 0.0, 0.0]
    for tau in ([0.0, 1.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [1e3, 0.0, 0.0, 0.0]):
        res = solver.solve(jac, np.array(tau))
        assert np.all(np.isfinite(res.tensions_n))
        assert np.all(res.tensions_n >= 5.0) and np.all(res.tensions_n <= 100.0)
        assert not res.feasible or res.residual_nm <= EQ_TOL
    assert not solver.solve(jac, np.array([0.0, 1.0, 0.0, 0.0])).feasible
    assert solver.solve(jac, np.array([0.5, 0.0, 0.0, 0.0])).feasible


def test_bad_input_raises_typed_errors(robot):
    alloc = TensionAllocator(robot)
    with pytest.raises(ControllerInputError, match='tau.shape'):
        alloc.allocate(np.zeros(4), np.zeros(3))
    with pytest.raises(ControllerInputError, match='not finite'):
        alloc.allocate(np.zeros(4), np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ControllerInputError, match='method'):
        TensionAllocator(robot, 'max_fun')
    with pytest.raises(ControllerInputError, match='t_max'):
        TensionAllocator(robot, t_min=50.0, t_max=10.0)
    with pytest.raises(ValueError):
        TensionSolver(4, 6, -1.0, 10.0)


def test_methods_are_named_by_the_enum():
    assert {m.value for m in AllocationMethod} == {'min_norm', 'min_sum', 'safety'}


def test_result_is_frozen_and_read_only(robot):
    res = TensionAllocator(robot).hold(np.array([0.6, 0.4, 0.0, 0.8]))
    with pytest.raises(Exception):
        res.feasible = True
    with pytest.raises(ValueError):
        res.tensions_n[0] = 1.0


def test_direct_solver_path_gives_the_public_osqp_api_result():
    rng = np.random.default_rng(9)
    fast = TensionSolver(4, 6, 5.0, 200.0, 'min_norm', exact_2d=False)
    public = TensionSolver(4, 6, 5.0, 200.0, 'min_norm', exact_2d=False)
    assert fast._raw is not None
    public._raw = None
    for _ in range(100):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = jac @ rng.uniform(5.0, 200.0, size=6) + rng.normal(scale=0.5, size=4)
        a, b = fast.solve(jac, tau), public.solve(jac, tau)
        assert a.feasible == b.feasible
        np.testing.assert_allclose(a.tensions_n, b.tensions_n, atol=1e-6)


def cold_socp(jac, tau, reaction, lo, hi):
    """Eq. 13 built from scratch for one state: min t s.t. ||w_k(T)|| <= c_k t, A T = tau,
    lo <= T <= hi over x = (T, t), one cold Clarabel solve (no nullspace parameterisation)."""
    import clarabel
    import scipy.sparse as sp
    n, m = jac.shape
    k, dim = reaction.offset.shape
    eye = np.eye(m)
    blocks = [np.hstack([jac, np.zeros((n, 1))]), np.hstack([eye, np.zeros((m, 1))]),
              np.hstack([-eye, np.zeros((m, 1))])]
    b = [tau, hi, -lo]
    for j in range(k):
        head = np.zeros((1, m + 1))
        head[0, m] = -1.0
        blocks += [head, np.hstack([-reaction.gain[j] / reaction.critical[j], np.zeros((dim, 1))])]
        b += [np.zeros(1), reaction.offset[j] / reaction.critical[j]]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    cost = np.zeros(m + 1)
    cost[m] = 1.0
    sol = clarabel.DefaultSolver(sp.csc_matrix((m + 1, m + 1)), cost, sp.csc_matrix(np.vstack(blocks)),
                                 np.concatenate(b), [clarabel.ZeroConeT(n), clarabel.NonnegativeConeT(2 * m)]
                                 + [clarabel.SecondOrderConeT(dim + 1)] * k, settings).solve()
    assert str(sol.status) == 'Solved', sol.status
    return np.asarray(sol.x[:m]), float(sol.x[m])


def test_safety_reaches_the_optimum_of_a_cold_socp_along_a_motion(robot):
    """The allocator (the certified 2-D solver, the kept Clarabel workspace as its fallback)
    gives the optimum of Eq. 13 built from scratch: max safety index within 1e-6 (relative). The minimising tensions need not be unique
    (the max is often set by one index that is flat along part of the nullspace), so only the
    index is compared; the tensions must make the torque within the bounds."""
    from exo_controller.reaction import ReactionModel
    alloc = TensionAllocator(robot, 'safety')
    model = ReactionModel(robot)
    lo, hi = robot.tension_min, robot.tension_max
    q0 = np.array([1.05812, 0.632265, 0.809743, 0.488101])
    rng = np.random.default_rng(31)
    compared = 0
    for s in np.linspace(0.0, 1.0, 40):
        q = q0 + s * np.array([-0.3, 0.2, -0.4, 0.5])
        qd, qdd = rng.normal(scale=0.3, size=4), rng.normal(scale=1.0, size=4)
        tau = robot.inverse_dynamics(q, qd, qdd)
        res = alloc.allocate(q, tau, qd, qdd)
        if not res.feasible:
            continue
        reaction = model.reaction_map(q, qd, qdd)
        _, index_ref = cold_socp(robot.cable_jacobian(q), tau, reaction, lo, hi)
        index = float(np.max(reaction.safety_indices(res.tensions_n)))
        assert index == pytest.approx(index_ref, rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(robot.cable_jacobian(q) @ res.tensions_n, tau, atol=EQ_TOL)
        assert np.all(res.tensions_n >= lo - BOUND_TOL) and np.all(res.tensions_n <= hi + BOUND_TOL)
        compared += 1
    assert compared >= 30


def test_allocation_result_is_a_frozen_dataclass_with_a_default_scale():
    """The hand-written __init__ (a dict update) keeps the dataclass: fields in order, scale
    1.0 by default, equality by value, frozen, `dataclasses.replace`."""
    import dataclasses
    from exo_controller.tension import AllocationResult
    t = np.array([1.0, 2.0])
    a = AllocationResult(t, True, 0.0, 1.0, 'min_norm', 1e-6, 'polygon min_norm')
    b = AllocationResult(tensions_n=t, feasible=True, residual_nm=0.0, margin_n=1.0,
                         method='min_norm', solve_time_s=1e-6, status='polygon min_norm')
    assert a == b and a.scale == 1.0
    assert [f.name for f in dataclasses.fields(a)] == [
        'tensions_n', 'feasible', 'residual_nm', 'margin_n', 'method', 'solve_time_s',
        'status', 'scale']
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.feasible = False
    assert dataclasses.replace(a, scale=0.5).scale == 0.5
    assert 'scale=1.0' in repr(a)


def test_the_compiled_clip_and_check_is_the_plain_float_one(robot):
    """The allocator's compiled clip and checks (`_clip_fit`) against the same in plain floats
    (plain_checks.clip_and_check): the same tensions, residual and margin, bits, on random
    tensions within, at and beyond the bounds (signed zeros, NaN), and A and tau in any
    layout, read-only or not."""
    from plain_checks import clip_and_check
    from exo_controller.tension import _clip_fit
    solver = TensionSolver(robot.nq, len(robot.cable_names), robot.tension_min,
                           robot.tension_max)
    rng = np.random.default_rng(31)
    lo, hi = solver.t_min, solver.t_max
    for k in range(3000):
        q = rng.uniform(robot.lower, robot.upper)
        jac, tau = robot.cable_jacobian(q), rng.normal(0.0, 5.0, robot.nq)
        t = rng.uniform(lo - 20.0, hi + 20.0)
        pick = rng.integers(0, t.size, 2)
        if k % 3 == 0:
            t[pick[0]] = rng.choice([lo[pick[0]], hi[pick[0]], 0.0, -0.0])
        if k % 7 == 0:
            t[pick[1]] = np.nan
        if k % 2:
            jac, tau = np.asfortranarray(jac), tau.copy()
            jac.setflags(write=False)
            tau.setflags(write=False)
        expected_t, residual, margin = clip_and_check(solver._lo, solver._hi, jac.tolist(),
                                                      tau.tolist(), t.tolist())
        got, fit = t.copy(), np.empty(2)
        _clip_fit(jac, tau, lo, hi, got, fit)
        assert got.tobytes() == np.array(expected_t).tobytes()
        assert np.array([residual, margin]).tobytes() == fit.tobytes()
