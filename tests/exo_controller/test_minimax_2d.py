"""The certified 2-D solver of paper 002 Eq. 13 (`minimax_2d`) against Clarabel's SOCP."""
from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from exo_controller.minimax_2d import min_max_norm_2d
from exo_controller.polygon_qp import feasible_tol
from exo_controller.tension import TensionSolver

INDEX_REL = 1e-7      # optimal max index, relative (Clarabel's own answer is off by up to 3e-8)
NEVER_ABOVE = 1e-9    # and never above Clarabel's by more than this (relative)
BOUND_TOL = 1e-7      # [N]
EQ_TOL = 1e-7         # [N m]


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


@pytest.fixture(scope='module')
def model(robot):
    from exo_controller.reaction import ReactionModel
    return ReactionModel(robot)


def tight_clarabel(lo, hi) -> TensionSolver:
    """The SOCP path (exact_2d=False) with tight tolerances: the oracle."""
    solver = TensionSolver(4, 6, lo, hi, 'safety', exact_2d=False)
    for name in ('tol_gap_abs', 'tol_gap_rel', 'tol_feas'):
        setattr(solver._clarabel_settings, name, 1e-12)
    solver._clarabel_settings.tol_ktratio = 1e-10
    return solver


def random_states(robot, model, count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = robot.tension_min, robot.tension_max
    for i in range(count):
        q = rng.uniform(robot.lower, robot.upper)
        jac = robot.cable_jacobian(q)
        if i % 2:
            tau = robot.gravity_torque(q) + rng.normal(scale=0.3, size=4)
        else:
            tau = jac @ rng.uniform(lo, hi)
        qd, qdd = rng.normal(scale=0.5, size=4), rng.normal(scale=1.0, size=4)
        yield jac, tau, model.reaction_map(q, qd, qdd)


def test_cable4_states_reach_the_socp_optimum_without_clarabel(robot, model):
    """2000 random cable4 states: the same feasibility as the SOCP path, the max safety index
    of tight Clarabel within INDEX_REL (the minimising tensions are often not unique on cable4:
    the elbow indices depend on one combination of the nullspace only), the torque made, the
    bounds kept, and Clarabel needed for at most 1 % of the feasible states."""
    lo, hi = robot.tension_min, robot.tension_max
    fast, oracle = TensionSolver(4, 6, lo, hi, 'safety'), tight_clarabel(lo, hi)
    feasible = fallback = 0
    worst = 0.0
    for jac, tau, reaction in random_states(robot, model, 2000, 2):
        res, ref = fast.solve(jac, tau, reaction), oracle.solve(jac, tau, reaction)
        assert res.feasible == ref.feasible, (res.status, ref.status)
        assert np.all(np.isfinite(res.tensions_n))
        if not res.feasible:
            continue
        feasible += 1
        fallback += res.status.endswith('(clarabel)')
        index = reaction.safety_indices(res.tensions_n).max()
        index_ref = reaction.safety_indices(ref.tensions_n).max()
        worst = max(worst, abs(index - index_ref) / index_ref)
        assert index == pytest.approx(index_ref, rel=INDEX_REL)
        assert index <= index_ref * (1.0 + NEVER_ABOVE)
        assert float(res.status.split('=')[1].split()[0]) == pytest.approx(index, rel=1e-5)
        np.testing.assert_allclose(jac @ res.tensions_n, tau, atol=EQ_TOL)
        assert np.all(res.tensions_n >= lo - BOUND_TOL) and np.all(res.tensions_n <= hi + BOUND_TOL)
    assert feasible >= 1500
    assert fallback <= 0.01 * feasible, fallback


def test_tensions_do_not_depend_on_the_history(robot, model):
    """The same state after different earlier states gives bit for bit the same tensions
    (Clarabel's kept workspace keeps the first problem's equilibration instead)."""
    lo, hi = robot.tension_min, robot.tension_max
    states = list(random_states(robot, model, 300, 5))
    forward, backward = TensionSolver(4, 6, lo, hi, 'safety'), TensionSolver(4, 6, lo, hi, 'safety')
    first = [forward.solve(*s) for s in states]
    last = [backward.solve(*s) for s in reversed(states)][::-1]
    compared = 0
    for a, b in zip(first, last):
        if a.feasible and not a.status.endswith('(clarabel)'):
            np.testing.assert_array_equal(a.tensions_n, b.tensions_n)
            compared += 1
    assert compared >= 200


# -- synthetic instances: any structure of the reaction vectors -----------------------------

def socp(vectors, t_bar, null_basis, lo, hi):
    """min t s.t. ||b_k + S_k m|| <= t, lo <= T_bar + N m <= hi, built cold: (m, t) or None."""
    v = np.asarray(vectors).transpose(0, 2, 1)     # (k, 3, 3): rows (b, S0, S1)
    k = v.shape[0]
    m = null_basis.shape[0]
    rows_a = [np.hstack([null_basis, np.zeros((m, 1))]), np.hstack([-null_basis, np.zeros((m, 1))])]
    rows_b = [hi - t_bar, t_bar - lo]
    for j in range(k):
        rows_a.append(np.vstack([[0.0, 0.0, -1.0], np.hstack([-v[j][:, 1:], np.zeros((3, 1))])]))
        rows_b.append(np.concatenate([[0.0], v[j][:, 0]]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for name in ('tol_gap_abs', 'tol_gap_rel', 'tol_feas'):
        setattr(settings, name, 1e-12)
    sol = clarabel.DefaultSolver(sp.csc_matrix((3, 3)), np.array([0.0, 0.0, 1.0]),
                                 sp.csc_matrix(np.vstack(rows_a)), np.concatenate(rows_b),
                                 [clarabel.NonnegativeConeT(2 * m)]
                                 + [clarabel.SecondOrderConeT(4)] * k, settings).solve()
    if str(sol.status) not in ('Solved', 'AlmostSolved'):
        return None
    return np.asarray(sol.x[:2]), float(sol.x[2])


def synthetic(rng, kind):
    """A random instance: 4 reaction vectors of one of several structures and a polygon."""
    m = 6
    null_basis = np.linalg.qr(rng.normal(size=(m, 2)))[0]
    lo = rng.uniform(1.0, 10.0, size=m)
    hi = lo + rng.uniform(20.0, 150.0, size=m)
    t_bar = rng.uniform(lo, hi) - null_basis @ rng.normal(scale=30.0, size=2)
    slopes = [rng.normal(scale=0.03, size=(3, 2)) for _ in range(4)]
    if kind in ('cable4', 'rank1'):
        w = rng.normal(size=2)
        slopes[1] = np.zeros((3, 2))                               # constant
        slopes[2] = np.outer(rng.normal(scale=0.03, size=3), w)    # rank 1, one direction
        slopes[3] = np.outer(rng.normal(scale=0.03, size=3), w * rng.uniform(-2.0, 2.0))
        if kind == 'rank1':
            slopes[0] = np.outer(rng.normal(scale=0.03, size=3), rng.normal(size=2))
    elif kind == 'tie':
        slopes[1] = slopes[0].copy()
    bases = [rng.normal(scale=1.0, size=3) for _ in range(4)]
    if kind == 'tie':
        bases[1] = bases[0].copy()
    vectors = [[b.tolist(), s[:, 0].tolist(), s[:, 1].tolist()] for b, s in zip(bases, slopes)]
    return vectors, t_bar, null_basis, lo, hi


@pytest.mark.parametrize('kind', ['generic', 'cable4', 'rank1', 'tie'])
def test_synthetic_instances_match_a_cold_socp(kind):
    """1000 random instances per structure (generic: four rank-2 S_k, a unique optimum;
    cable4: one rank 2, one constant, two rank 1 of one direction; rank1: rank-1 S_k of two
    directions; tie: two identical vectors): the optimal value of a cold SOCP within INDEX_REL
    and never above it, inside the polygon; the minimiser itself where the optimum is unique
    (generic: Clarabel's is off by up to 5e-3 where the optimum is flat); None (not certified:
    three quadratics active in the interior, not enumerated) never for the cable4 structures,
    in at most 15 % of the others."""
    rng = np.random.default_rng({'generic': 1, 'cable4': 2, 'rank1': 3, 'tie': 4}[kind])
    solved = none = 0
    distances = []
    for _ in range(1000):
        vectors, t_bar, null_basis, lo, hi = synthetic(rng, kind)
        tol = feasible_tol(hi)
        found = min_max_norm_2d(vectors, t_bar.tolist(), null_basis[:, 0].tolist(),
                                null_basis[:, 1].tolist(), lo.tolist(), hi.tolist(), tol)
        ref = socp(vectors, t_bar, null_basis, lo, hi)
        if ref is None:
            assert found is None
            continue
        if found is None:
            none += 1
            continue
        solved += 1
        m_opt = np.array(found)
        assert np.all(np.isfinite(m_opt))
        t = t_bar + null_basis @ m_opt
        assert np.all(t >= lo - 2 * tol) and np.all(t <= hi + 2 * tol)
        v = np.asarray(vectors).transpose(0, 2, 1)
        value = np.linalg.norm(v[:, :, 0] + v[:, :, 1:] @ m_opt, axis=1).max()
        assert value == pytest.approx(ref[1], rel=INDEX_REL, abs=1e-12)
        assert value <= ref[1] * (1.0 + NEVER_ABOVE) + 1e-12
        distances.append(np.abs(m_opt - ref[0]).max())
    assert solved >= 800
    assert none <= (0 if kind in ('cable4', 'rank1') else 0.15 * (solved + none)), none
    if kind == 'generic':
        assert np.percentile(distances, 95) <= 1e-5 and max(distances) <= 1e-2


def test_degenerate_inputs_give_none_or_a_finite_optimum():
    """All vectors constant (nothing to minimise: None, Clarabel decides), an empty polygon,
    and a polygon squeezed to a segment (lo == hi for one cable)."""
    rng = np.random.default_rng(7)
    vectors, t_bar, null_basis, lo, hi = synthetic(rng, 'generic')
    n0, n1 = null_basis[:, 0].tolist(), null_basis[:, 1].tolist()
    tol = feasible_tol(hi)
    flat = [[b, [0.0] * 3, [0.0] * 3] for b, _, _ in vectors]
    assert min_max_norm_2d(flat, t_bar.tolist(), n0, n1, lo.tolist(), hi.tolist(), tol) is None
    far = (t_bar + 1e4).tolist()
    assert min_max_norm_2d(vectors, far, n0, n1, lo.tolist(), hi.tolist(), tol) is None
    checked = 0
    for _ in range(200):
        vectors, t_bar, null_basis, lo, hi = synthetic(rng, 'generic')
        m_in = rng.normal(scale=5.0, size=2)
        t_in = t_bar + null_basis @ m_in
        lo, hi = np.minimum(lo, t_in - 1.0), np.maximum(hi, t_in + 1.0)
        lo[0] = hi[0] = t_in[0]                                  # cable 0 fixed: a segment
        ref = socp(vectors, t_bar, null_basis, lo, hi)
        found = min_max_norm_2d(vectors, t_bar.tolist(), null_basis[:, 0].tolist(),
                                null_basis[:, 1].tolist(), lo.tolist(), hi.tolist(),
                                feasible_tol(hi))
        if ref is None or found is None:
            continue
        v = np.asarray(vectors).transpose(0, 2, 1)
        value = np.linalg.norm(v[:, :, 0] + v[:, :, 1:] @ np.array(found), axis=1).max()
        assert value == pytest.approx(ref[1], rel=1e-6)
        checked += 1
    assert checked >= 100
