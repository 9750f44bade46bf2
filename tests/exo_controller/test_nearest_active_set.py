"""nearest_active_set (warm-started primal active set, KKT-certified) against scipy's BVLS,
Clarabel's QP and the BVLS port it stands in front of, on cable4 and degenerate problems; its
compiled kernel against the same source run by the interpreter."""
from __future__ import annotations

import types

import clarabel
import numba
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from exo_controller.feasibility import nullspace_split_2d
from exo_controller.nearest_active_set import (_ROOT, _active_set, _chol4_last_dependent,
                                               _chol_skipping, _kernel_inputs,
                                               nearest_active_set, nearest_with_fit)
from exo_controller.polygon_qp import feasible_tol, min_norm_2d_dual, min_sum_2d_simplex
from exo_controller.tension import _bvls

T_TOL = 1e-6          # [N] against the unique minimiser (scipy's BVLS)
RESIDUAL_NM = 1e-9    # [N m] a minimiser: scipy's residual norm up to this


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def scipy_nearest(jac, tau, lo, hi):
    return np.clip(lsq_linear(jac, tau, bounds=(lo, hi), method='bvls', tol=1e-12).x, lo, hi)


def clarabel_nearest(jac, tau, lo, hi):
    """min 1/2 ||A T - tau||^2 over the box as a QP (interior point, tight tolerances)."""
    m = jac.shape[1]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    a_mat = sp.csc_matrix(np.vstack([np.eye(m), -np.eye(m)]))
    solver = clarabel.DefaultSolver(sp.csc_matrix(jac.T @ jac), -(jac.T @ tau), a_mat,
                                    np.concatenate([hi, -lo]),
                                    [clarabel.NonnegativeConeT(2 * m)], settings)
    return np.clip(np.asarray(solver.solve().x), lo, hi)


def minimiser_width(jac, ref, lo, hi) -> float:
    """How far the minimisers spread [N]: they share A T, so they are ref + N z within the box
    (N a nullspace basis of A); the widest z-range of that polytope by HiGHS (0: unique)."""
    from scipy.optimize import linprog
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.count_nonzero(sv > 1e-9 * max(sv.max(initial=0.0), 1e-300)))
    null = vt[rank:].T
    if null.shape[1] == 0:
        return 0.0
    a_ub = np.vstack([null, -null])
    b_ub = np.concatenate([hi - ref, ref - lo])
    width = 0.0
    for k in range(null.shape[1]):
        c = np.zeros(null.shape[1])
        c[k] = 1.0
        bounds = [(None, None)] * null.shape[1]
        low = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method='highs')
        high = linprog(-c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method='highs')
        width = max(width, high.x[k] - low.x[k])
    return width


def assert_minimiser(x, jac, tau, lo, hi, ref) -> bool:
    """x is admissible, finite and as close to tau as the reference (so A x = A ref: the
    residual is strictly convex in A T); True when it is the reference point too (within
    T_TOL), which must hold where the minimiser is unique."""
    x = np.asarray(x)
    assert np.isfinite(x).all()
    assert np.all(x >= lo) and np.all(x <= hi)
    assert np.linalg.norm(jac @ x - tau) <= np.linalg.norm(jac @ ref - tau) + RESIDUAL_NM
    same = float(np.max(np.abs(x - ref))) <= T_TOL
    if not same:
        assert minimiser_width(jac, ref, lo, hi) > 1e-7, (x, ref)
    return same


def cable4_cases(robot, count, seed, method):
    """(jac, tau, certificate, t_bar) of random cable4 states whose polygon is empty, with the
    bounds that proved it (the dual QP's or the simplex's, as the allocator has them)."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.tension_min, robot.tension_max
    tol = feasible_tol(hi)
    cases = []
    for _ in range(count):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=rng.choice([0.55, 2.0]), size=4)
        split = nullspace_split_2d(jac, tau)
        certificate = []
        if method == 'min_norm':
            empty = min_norm_2d_dual(*split, lo.tolist(), hi.tolist(), tol, certificate) is None
        else:
            got, _ = min_sum_2d_simplex(*split, lo.tolist(), hi.tolist(), tol, (0, 1),
                                        certificate)
            empty = got is None
        if empty and certificate:
            cases.append((jac, tau, certificate, split[0]))
    return cases


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_cable4_empty_polygons_give_the_minimiser_of_scipy_and_clarabel(robot, method):
    """2000 random states, about a quarter of them infeasible, started from the certificate:
    every point returned is a minimiser (scipy's residual), the unique one (scipy's and
    Clarabel's T within 1e-6 N) wherever the minimiser is unique (HiGHS measures the spread
    of the minimisers otherwise); None (BVLS then runs) on under 2 %."""
    lo, hi = robot.tension_min, robot.tension_max
    cases = cable4_cases(robot, 2000, 40 if method == 'min_norm' else 41, method)
    assert len(cases) >= 300
    nones = same = 0
    for k, (jac, tau, certificate, _) in enumerate(cases):
        x = nearest_active_set(jac, tau, lo.tolist(), hi.tolist(), certificate)
        if x is None:
            nones += 1
            continue
        ref = scipy_nearest(jac, tau, lo, hi)
        same += assert_minimiser(x, jac, tau, lo, hi, ref)
        if k % 4 == 0:
            qp = clarabel_nearest(jac, tau, lo, hi)
            assert np.linalg.norm(jac @ np.array(x) - tau) <= (
                np.linalg.norm(jac @ qp - tau) + RESIDUAL_NM)
    assert nones <= 0.02 * len(cases)
    assert same >= 0.9 * (len(cases) - nones)     # the rest: segments of minimisers


def test_bvls_with_the_fast_path_gives_the_old_port_where_the_minimiser_is_unique(robot):
    """_bvls(bounded=...) now answers by the active-set method first: the same T as the BVLS
    port's own steps (bounded_least_squares, scipy's) wherever the minimiser is unique."""
    lo, hi = robot.tension_min, robot.tension_max
    checked = 0
    for jac, tau, certificate, t_bar in cable4_cases(robot, 1000, 42, 'min_norm'):
        x = _bvls(jac, tau, lo.tolist(), hi.tolist(), x0=t_bar, bounded=certificate)
        port = _bvls(jac, tau, lo.tolist(), hi.tolist())
        if x is None:
            continue
        assert_minimiser(x, jac, tau, lo, hi, np.array(port))
        checked += 1
    assert checked >= 150


def random_problem(rng, n, kind):
    m = n + 2
    jac = rng.normal(scale=0.05, size=(n, m))
    if kind == 'zeros':
        jac[rng.random((n, m)) < 0.35] = 0.0
    elif kind == 'repeated':
        jac[:, 3 % m] = jac[:, 1]
    elif kind == 'rank':
        jac[-1] = 0.5 * jac[0]
    elif kind == 'zero_column':
        jac[:, 0] = 0.0
    lo = rng.uniform(0.0, 10.0, size=m)
    hi = lo + rng.uniform(0.5, 150.0, size=m)
    tau = jac @ rng.uniform(lo - 60.0, hi + 60.0)
    return jac, tau, lo, hi


@pytest.mark.parametrize('kind', ['plain', 'zeros', 'repeated', 'rank', 'zero_column'])
@pytest.mark.parametrize('n', [1, 2, 3, 4])
def test_any_start_on_degenerate_problems_gives_a_minimiser_or_none(n, kind):
    """Random and deliberately degenerate Jacobians (structural zeros, repeated and zero
    columns, rank deficiency), started from random active sets (empty, full, duplicated
    entries): whatever comes back is admissible, finite and a minimiser; most come back."""
    rng = np.random.default_rng(100 * n + len(kind))
    answered = 0
    for trial in range(150):
        jac, tau, lo, hi = random_problem(rng, n, kind)
        m = n + 2
        size = trial % (m + 1)
        cables = rng.choice(m, size=size, replace=False).tolist()
        start = [(int(j), bool(rng.random() < 0.5)) for j in cables]
        if trial % 7 == 0 and start:
            start.append(start[0])                       # a duplicate entry is ignored
        x = nearest_active_set(jac, tau, lo.tolist(), hi.tolist(), start)
        if x is None:
            continue
        answered += 1
        ref = scipy_nearest(jac, tau, lo, hi)
        assert_minimiser(x, jac, tau, lo, hi, ref)
    assert answered >= 60


def test_bounds_touching_and_a_zero_jacobian():
    """A box of zero width in one cable (t_min = t_max there is refused by the solver's
    check, so nearly: 1e-9 N), and A = 0 (every T a minimiser): admissible, finite, optimal."""
    rng = np.random.default_rng(5)
    for _ in range(100):
        jac, tau, lo, hi = random_problem(rng, 4, 'plain')
        hi[2] = lo[2] + 1e-9
        x = nearest_active_set(jac, tau, lo.tolist(), hi.tolist(), [(2, True)])
        if x is not None:
            assert_minimiser(x, jac, tau, lo, hi, scipy_nearest(jac, tau, lo, hi))
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    x = nearest_active_set(np.zeros((4, 6)), np.ones(4), lo.tolist(), hi.tolist(),
                           [(0, False)])
    assert x is None or (np.all(np.asarray(x) >= lo) and np.all(np.asarray(x) <= hi))


@pytest.mark.parametrize('scale', [1e-150, 1e150, 1e200])
def test_tiny_and_huge_jacobians_never_give_nan(scale):
    """Underflow (a zero Gram matrix) and overflow (inf - inf in the Cholesky, NaN after):
    None or finite admissible tensions, never NaN."""
    rng = np.random.default_rng(6)
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    for _ in range(200):
        jac = rng.normal(scale=scale, size=(4, 6))
        tau = jac @ rng.uniform(-50.0, 200.0, size=6)
        with np.errstate(over='ignore', invalid='ignore'):       # A^T A overflows at 1e200
            x = nearest_active_set(jac, tau, lo.tolist(), hi.tolist(), [(0, True), (1, False)])
        assert x is None or (np.isfinite(x).all() and np.all(np.asarray(x) >= lo)
                             and np.all(np.asarray(x) <= hi))


def _skipping(gram, rhs):
    """_chol_skipping in the form (z, null) or None."""
    k = len(rhs)
    z, null, low, kept = np.empty(4), np.empty((2, 4)), np.empty((4, 4)), np.empty(4, np.int64)
    count = _chol_skipping(np.array(gram), np.array(rhs), k, _ROOT, low, kept, z, null)
    return None if count == 0 else (z[:k].tolist(), null[:count, :k].tolist())


def _last_dependent(gram, rhs):
    """_chol4_last_dependent in the form (z, null) or None."""
    z, null = np.empty(4), np.empty((2, 4))
    if not _chol4_last_dependent(np.array(gram), np.array(rhs), _ROOT, z, null):
        return None
    return z.tolist(), null[:1].tolist()


def test_singular_gram_solutions_are_lstsq_minimum_norm():
    """_chol_skipping and its unrolled k = 4 form on singular Gram matrices (one or two
    dependent columns): the minimum-norm solution numpy's lstsq gives, and a nullspace basis
    of A_F; the unrolled form declines what it does not cover."""
    rng = np.random.default_rng(7)
    unrolled = 0
    for trial in range(400):
        k = 2 + trial % 3
        a = rng.normal(size=(4, k))
        dependent = 1 + trial % 2 if k > 2 else 1
        for d in range(dependent):
            a[:, k - 1 - d] = a[:, :k - dependent] @ rng.normal(size=k - dependent)
        if trial % 5 == 0:
            a[:, [0, k - 1]] = a[:, [k - 1, 0]]          # the dependent column first
        b = rng.normal(size=4)
        gram, rhs = (a.T @ a).tolist(), (a.T @ b).tolist()
        ref = np.linalg.lstsq(a, b, rcond=None)[0]
        for fn in (_skipping, _last_dependent):
            if fn is _last_dependent and k != 4:
                continue
            found = fn(gram, rhs)
            if found is None:
                assert fn is _last_dependent
                continue
            unrolled += fn is _last_dependent
            z, null = found
            np.testing.assert_allclose(z, ref, rtol=0.0, atol=1e-7 * (1.0 + np.abs(ref).max()))
            for v in null:
                assert np.linalg.norm(a @ np.array(v)) <= 1e-9 * np.linalg.norm(v)
    assert unrolled >= 40


def interpreted(dispatcher):
    """The Python source of a numba kernel run by the interpreter: its py_func and those of
    the compiled functions it calls, with globals naming one another's py_func."""
    namespace = dict(dispatcher.py_func.__globals__)
    for name, value in list(namespace.items()):
        if isinstance(value, numba.core.dispatcher.Dispatcher):
            f = value.py_func
            namespace[name] = types.FunctionType(f.__code__, namespace, f.__name__,
                                                 f.__defaults__, f.__closure__)
    return namespace[dispatcher.py_func.__name__]


def test_the_kernel_is_compiled_once_at_import_for_one_signature(robot):
    """One signature, compiled (or loaded from the cache) at import: calls with list and
    read-only bounds add none (a call inside a control cycle never compiles)."""
    lo, hi = robot.tension_min, robot.tension_max
    assert not lo.flags.writeable
    assert len(_active_set.signatures) == 1
    for jac, tau, certificate, _ in cable4_cases(robot, 60, 43, 'min_norm')[:5]:
        a = nearest_active_set(jac, tau, lo, hi, certificate)
        b = nearest_active_set(jac, tau, lo.tolist(), hi.tolist(), certificate)
        assert a == b
    assert len(_active_set.signatures) == 1


def test_compiled_kernel_gives_the_bits_of_its_python_source(robot):
    """The compiled kernel against its own source interpreted (numpy float64 scalars, libm's
    pow for the square roots as CPython's float **): the same bits and the same None, on
    cable4's empty polygons (both certificates), degenerate Jacobians from random starts,
    every cable on a bound at the start (no sub-problem), singular sub-problems (repeated and
    zero columns, A = 0) and more than four free cables (None)."""
    reference = interpreted(_active_set)
    cases = [(jac, tau, robot.tension_min, robot.tension_max, certificate)
             for method, seed in (('min_norm', 44), ('min_sum', 45))
             for jac, tau, certificate, _ in cable4_cases(robot, 300, seed, method)]
    rng = np.random.default_rng(46)
    for n in (1, 2, 4):
        for kind in ('plain', 'zeros', 'repeated', 'rank', 'zero_column'):
            for trial in range(30):
                jac, tau, lo, hi = random_problem(rng, n, kind)
                m = n + 2
                cables = rng.choice(m, size=trial % (m + 1), replace=False).tolist()
                start = [(int(j), bool(rng.random() < 0.5)) for j in cables]
                cases.append((jac, tau, lo, hi, start + start[:1]))
    jac, tau, lo, hi = random_problem(rng, 4, 'plain')
    cases.append((jac, tau, lo, hi, [(j, j % 2 == 0) for j in range(6)]))   # all on bounds
    cases.append((jac, tau, lo, hi, []))                                     # 6 free: None
    cases.append((np.zeros((4, 6)), np.ones(4), lo, hi, [(0, False)]))       # singular
    answered = declined = 0
    for jac, tau, lo, hi, start in cases:
        inputs = _kernel_inputs(jac, tau, lo, hi, start, 1e-10)
        outputs = []
        for kernel in (_active_set, reference):
            x, fit = np.empty(jac.shape[1]), np.empty(2)
            with np.errstate(all='ignore'):
                ok = kernel(*inputs, x, fit)
            outputs.append((ok, x.tolist(), fit.tolist()) if ok else ok)
        assert outputs[0] == outputs[1]
        answered += outputs[0] is not False
        declined += outputs[0] is False
    assert answered >= 400 and declined >= 20
    jac, tau, lo, hi, _ = cases[-2]
    assert not _active_set(*_kernel_inputs(jac, tau, lo, hi, [], 1e-10), np.empty(6),
                           np.empty(2))


def test_the_fit_is_the_allocators_plain_float_residual_and_margin(robot):
    """nearest_with_fit's residual and margin: the bits of the allocator's checks in plain
    floats (plain_checks.residual_margin) on the same tensions."""
    from plain_checks import residual_margin
    from exo_controller.tension import TensionSolver
    solver = TensionSolver(4, 6, robot.tension_min, robot.tension_max)
    checked = 0
    for jac, tau, certificate, _ in cable4_cases(robot, 400, 47, 'min_norm'):
        found = nearest_with_fit(jac, tau, solver.t_min, solver.t_max, certificate)
        if found is None:
            continue
        t, residual, margin = found
        assert t.tolist() == nearest_active_set(jac, tau, solver._lo, solver._hi, certificate)
        assert (residual, margin) == residual_margin(solver._lo, solver._hi, jac.tolist(),
                                                     tau.tolist(), t.tolist())
        checked += 1
    assert checked >= 50
