"""HTF torque smoothing (paper 001, Eqs. 7-9, Table 1)."""
from fractions import Fraction

import numpy as np
import pytest

from exo_controller.errors import ControllerInputError
from exo_controller.htf import (HTF_STEPS, HtfSmoother, htf_arguments, htf_fraction,
                                htf_interval, htf_ramp)

# paper 001, Table 1, row by row (k = 0..N)
TABLE_1 = {
    2: ['-5', '0', '5'],
    4: ['-5', '-2.5', '0', '2.5', '5'],
    6: ['-5', '-10/3', '-5/3', '0', '5/3', '10/3', '5'],
    8: ['-5', '-15/4', '-10/4', '-5/4', '0', '5/4', '10/4', '15/4', '5'],
    10: ['-5', '-4', '-3', '-2', '-1', '0', '1', '2', '3', '4', '5'],
}


@pytest.mark.parametrize('steps', HTF_STEPS)
def test_step_by_step_arguments_reproduce_table_1(steps):
    expected = np.array([float(Fraction(x)) for x in TABLE_1[steps]])
    got = htf_arguments(steps)
    assert got.shape == (steps + 1,)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize('steps', HTF_STEPS)
@pytest.mark.parametrize('tau0, taud', [(0.0, 2.0), (2.0, -2.0), (-2.0, 2.0), (-1.5, -0.25)])
def test_ramp_reaches_target_in_n_steps_monotonically(steps, tau0, taud):
    ramp = htf_ramp(tau0, taud, steps)
    assert ramp[0] == tau0
    assert ramp[steps] == pytest.approx(taud, abs=1e-15)
    d = np.diff(ramp) * np.sign(taud - tau0)
    assert np.all(d > 0.0)
    printed = htf_ramp(tau0, taud, steps, exact_ends=False)   # Eq. 9 as printed
    assert abs(printed[-1] - taud) == pytest.approx(abs(taud - tau0) * 0.5 * (1 - np.tanh(5)))


def test_interval_mapping_is_eq_8_and_symmetric():
    tau = np.linspace(0.0, 2.0, 11)
    out = htf_interval(tau, 0.0, 2.0, exact_ends=False)
    f = 10 * (tau - 0.0) / 2.0 - 5
    np.testing.assert_allclose(out, 0.0 + 0.5 * 2.0 * (1 + np.tanh(f)), rtol=0, atol=1e-15)
    assert htf_interval(1.0, 0.0, 2.0) == pytest.approx(1.0)
    assert htf_interval(2.0, 0.0, 2.0) == 2.0 and htf_interval(0.0, 0.0, 2.0) == 0.0
    assert htf_interval(3.0, 1.0, 1.0) == 1.0           # no step, no division by zero
    assert htf_fraction(0.0) == 0.5


def test_smoother_ramps_a_step_and_passes_smooth_demand():
    sm = HtfSmoother(2, steps=4, step_threshold_nm=0.5)
    assert np.all(sm.step([0.0, 0.0]) == 0.0)
    outs = [sm.step([2.0, 0.1]) for _ in range(6)]
    joint0 = [o[0] for o in outs]
    np.testing.assert_allclose(joint0[:4], htf_ramp(0.0, 2.0, 4)[1:], atol=1e-15)
    assert joint0[3] == 2.0 and joint0[5] == 2.0
    assert [o[1] for o in outs] == [0.1] * 6          # below the threshold: passes through


def test_smoother_ramp_from_zero_after_enable_never_jumps():
    sm = HtfSmoother(1, steps=10)
    sm.ramp_from([0.0])
    outs = np.array([sm.step([3.0])[0] for _ in range(12)])
    assert np.all(np.diff(np.r_[0.0, outs]) >= 0.0)
    assert np.max(np.diff(np.r_[0.0, outs])) < 3.0 / 2
    assert outs[9] == 3.0 and outs[-1] == 3.0


def test_smoother_disabled_and_bad_steps():
    sm = HtfSmoother(1, steps=0)
    assert sm.step([5.0])[0] == 5.0 and sm.step([-5.0])[0] == -5.0
    with pytest.raises(ControllerInputError, match='htf_steps'):
        HtfSmoother(1, steps=-1)
    with pytest.raises(ControllerInputError, match='htf_steps'):
        htf_arguments(0)


def test_smoother_passes_a_fast_smooth_demand_without_lag():
    sm = HtfSmoother(1, steps=10, step_threshold_nm=0.5)
    demand = np.sin(np.linspace(0.0, 6.0, 600)) * 30.0       # up to 0.3 N m per cycle, curved
    out = np.array([sm.step([d])[0] for d in demand])
    np.testing.assert_array_equal(out, demand)


class _VectorHtf(HtfSmoother):
    """Every cycle through the vector form, settled or not (the oracle of the settled cycles
    in plain floats)."""

    _settled = property(lambda self: False, lambda self, value: None)


def test_the_settled_cycles_in_floats_are_the_vector_form():
    """Random demands (smooth runs, steps, ramps from a torque, resets, demands given with and
    without their list): the same outputs bit for bit as the vector form in every cycle."""
    rng = np.random.default_rng(23)
    for steps in (0, 2, 10):
        fast, ref = HtfSmoother(4, steps, 0.5), _VectorHtf(4, steps, 0.5)
        demand = np.zeros(4)
        passed = 0
        for k in range(3000):
            event = rng.uniform()
            if event < 0.01:
                for s in (fast, ref):
                    s.reset()
            elif event < 0.02:
                tau = rng.uniform(-5.0, 5.0, 4)
                joints = rng.uniform(size=4) < 0.5 if rng.uniform() < 0.5 else None
                for s in (fast, ref):
                    s.ramp_from(tau, joints)
            demand = demand + (rng.uniform(-3.0, 3.0, 4) if rng.uniform() < 0.05
                               else rng.uniform(-0.1, 0.1, 4))
            given = demand.tolist() if rng.uniform() < 0.5 else None
            passed += fast._settled and fast._last_list is not None
            assert fast.step(demand, given).tobytes() == ref.step(demand).tobytes()
            assert fast.output.tobytes() == ref.output.tobytes()
            assert fast.ramping.tolist() == ref.ramping.tolist()
        assert steps < 2 or passed > 1000      # the settled path ran
