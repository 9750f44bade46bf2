"""Tension feasibility of motion states and its margin LP against scipy HiGHS."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.errors import ControllerInputError
from exo_controller.feasibility import TensionFeasibility, max_margin, max_margin_batch


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def oracle_margin(jac, tau, lo, hi) -> float:
    """max s s.t. jac T = tau, T - lo >= s, hi - T >= s, over (T, s), by HiGHS."""
    m = jac.shape[1]
    c = np.zeros(m + 1)
    c[-1] = -1.0
    eye = np.eye(m)
    a_ub = np.block([[-eye, np.ones((m, 1))], [eye, np.ones((m, 1))]])
    b_ub = np.concatenate([-lo, hi])
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=np.hstack([jac, np.zeros((jac.shape[0], 1))]),
                  b_eq=tau, bounds=[(None, None)] * (m + 1), method='highs')
    assert res.status == 0, res.message
    return float(res.x[-1])


def test_state_verdicts_and_margins_agree_with_highs(robot):
    feas = TensionFeasibility(robot)
    rng = np.random.default_rng(8)
    verdicts = []
    for _ in range(300):
        q = rng.uniform(robot.lower, robot.upper)
        qd = rng.normal(scale=0.5, size=robot.nq)
        qdd = rng.normal(scale=2.0, size=robot.nq)
        ok, margin = feas(q, qd, qdd)
        ref = oracle_margin(robot.cable_jacobian(q), robot.inverse_dynamics(q, qd, qdd),
                            robot.tension_min, robot.tension_max)
        assert margin == pytest.approx(ref, abs=1e-6)
        assert ok == (ref >= 0.0)
        verdicts.append(ok)
        sol = feas.solve(q, qd, qdd)
        if ok:   # the tensions achieving the margin make the torque and keep the margin
            np.testing.assert_allclose(robot.cable_jacobian(q) @ sol.tensions_n,
                                       robot.inverse_dynamics(q, qd, qdd), atol=1e-6)
            assert np.min(np.minimum(sol.tensions_n - robot.tension_min,
                                     robot.tension_max - sol.tensions_n)) >= margin - 1e-6
    assert 0 < sum(verdicts) < len(verdicts)


def test_batch_equals_single_calls_and_custom_bounds():
    rng = np.random.default_rng(1)
    jac = rng.normal(scale=0.05, size=(50, 4, 6))
    tau = rng.normal(scale=3.0, size=(50, 4))
    margins, _, _ = max_margin_batch(jac, tau, 2.0, 80.0)
    for k in range(50):
        assert margins[k] == pytest.approx(max_margin(jac[k], tau[k], 2.0, 80.0).margin_n, abs=1e-12)
        assert margins[k] == pytest.approx(oracle_margin(jac[k], tau[k], np.full(6, 2.0),
                                                         np.full(6, 80.0)), abs=1e-6)


def test_singular_jacobian_outside_range_is_infeasible_with_minus_inf_margin():
    jac = np.zeros((4, 6))
    jac[0, :2] = [0.05, -0.05]
    sol = max_margin(jac, np.array([0.0, 1.0, 0.0, 0.0]), 5.0, 100.0)
    assert not sol.feasible and sol.margin_n == -np.inf
    sol = max_margin(jac, np.array([0.5, 0.0, 0.0, 0.0]), 5.0, 100.0)
    assert sol.feasible and sol.margin_n == pytest.approx(
        oracle_margin(jac, np.array([0.5, 0.0, 0.0, 0.0]), np.full(6, 5.0), np.full(6, 100.0)), abs=1e-6)


def test_bad_input_raises(robot):
    feas = TensionFeasibility(robot)
    with pytest.raises(ControllerInputError, match='qd.shape'):
        feas(np.zeros(4), np.zeros(3), np.zeros(4))
    with pytest.raises(ControllerInputError, match='not finite'):
        feas(np.zeros(4), np.zeros(4), np.array([0.0, np.inf, 0.0, 0.0]))
    from exo_description.model import load_robot
    with pytest.raises(ControllerInputError, match='not cable driven'):
        TensionFeasibility(load_robot('rehab4'))


def test_batch_of_states_equals_single_calls(robot):
    feas = TensionFeasibility(robot)
    rng = np.random.default_rng(12)
    q = rng.uniform(robot.lower, robot.upper, size=(60, robot.nq))
    qd = rng.normal(scale=0.5, size=q.shape)
    qdd = rng.normal(scale=2.0, size=q.shape)
    ok, margins = feas.batch(q, qd, qdd)
    for k in range(len(q)):
        ok_k, m_k = feas(q[k], qd[k], qdd[k])
        assert ok[k] == ok_k and margins[k] == pytest.approx(m_k, abs=1e-12)
    with pytest.raises(ControllerInputError, match='must match'):
        feas.batch(q, qd[:5], qdd)
