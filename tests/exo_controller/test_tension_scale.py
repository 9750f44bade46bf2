"""TensionSolver.max_scale (Clarabel workspace kept and updated) against a HiGHS LP per state."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.errors import ControllerInputError
from exo_controller.tension import TensionSolver


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def highs_scale(jac, base, extra, lo, hi):
    """max s over (T, s): A T - s extra = base, lo <= T <= hi, 0 <= s <= 1; None if infeasible."""
    m = jac.shape[1]
    cost = np.zeros(m + 1)
    cost[m] = -1.0
    res = linprog(cost, A_eq=np.hstack([jac, -extra[:, None]]), b_eq=base,
                  bounds=list(zip(lo, hi)) + [(0.0, 1.0)], method='highs')
    assert res.status in (0, 2), res.message
    return float(res.x[m]) if res.status == 0 else None


def test_max_scale_matches_highs_on_400_states_in_one_workspace(robot):
    rng = np.random.default_rng(30)
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(robot.nq, len(robot.cable_names), lo, hi)
    kinds = {'none': 0, 'partial': 0, 'full': 0}
    for _ in range(400):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        got, ref = solver.max_scale(jac, g, extra), highs_scale(jac, g, extra, lo, hi)
        assert (got is None) == (ref is None), (got, ref)
        if got is None:
            kinds['none'] += 1
            continue
        assert got == pytest.approx(ref, abs=1e-7)
        kinds['full' if ref > 1.0 - 1e-9 else 'partial'] += 1
    assert min(kinds.values()) >= 20, kinds


def test_max_scale_rejects_nan_naming_the_field():
    solver = TensionSolver(4, 6, 5.0, 100.0)
    jac = np.full((4, 6), 0.05)
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, [np.nan, 0.0, 0.0, 0.0], np.zeros(4))
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, np.zeros(4), [0.0, np.inf, 0.0, 0.0])
