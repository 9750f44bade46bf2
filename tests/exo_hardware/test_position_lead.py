"""The bridge's position lead: a late CSP set-point advanced along its velocity by its extra age."""
import numpy as np
import pytest

from exo_hardware.backend import ActuatorCommand
from exo_hardware.position_lead import PositionLead

NAMES = ('a', 'b')
LO, HI = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
MS = 1_000_000


def cmd(position=(0.0, 0.5), velocity=(1.0, -2.0), effort=None):
    return ActuatorCommand(NAMES, position=np.array(position), velocity=np.array(velocity),
                           effort=None if effort is None else np.array(effort))


def usual(lead, age_ms=8, n=10):
    """n commands, each first applied `age_ms` after its stamp: that is the usual age."""
    for k in range(n):
        lead.set(cmd(), stamp_ns=k * 10 * MS, now_ns=k * 10 * MS + age_ms * MS)


def test_a_command_of_the_usual_age_is_applied_as_it_is():
    lead = PositionLead(LO, HI, 0.1)
    usual(lead)
    c = cmd(effort=(0.3, 0.4))
    lead.set(c, stamp_ns=1000 * MS, now_ns=1008 * MS)
    assert lead.at(1008 * MS) is c and lead.last_lead_s == 0.0


def test_a_late_or_unrenewed_command_is_advanced_by_its_extra_age_with_its_feed_forward():
    lead = PositionLead(LO, HI, 0.1)
    usual(lead)
    lead.set(cmd(effort=(0.3, 0.4)), stamp_ns=1000 * MS, now_ns=1030 * MS)  # 22 ms late
    out = lead.at(1030 * MS)
    np.testing.assert_allclose(out.position, [0.022, 0.456])
    np.testing.assert_allclose(out.velocity, [1.0, -2.0])
    np.testing.assert_allclose(out.effort, [0.3, 0.4])
    assert lead.last_lead_s == pytest.approx(0.022)
    np.testing.assert_allclose(lead.at(1058 * MS).position, [0.05, 0.4])  # no new command


def test_past_the_longest_lead_the_set_point_stops_and_its_velocity_is_zero():
    lead = PositionLead(LO, HI, 0.1)
    usual(lead)
    lead.set(cmd(), stamp_ns=1000 * MS, now_ns=1008 * MS)
    out = lead.at(1300 * MS)
    np.testing.assert_allclose(out.position, [0.1, 0.3])
    np.testing.assert_array_equal(out.velocity, [0.0, 0.0])


def test_one_late_command_does_not_change_the_usual_age():
    lead = PositionLead(LO, HI, 0.1)
    usual(lead, n=49)
    lead.set(cmd(), stamp_ns=1000 * MS, now_ns=1090 * MS)
    assert lead.usual_age_s == pytest.approx(0.008)


def test_a_copy_of_the_held_command_is_not_a_new_age_sample():
    lead = PositionLead(LO, HI, 0.1)
    lead.set(cmd(), stamp_ns=1000 * MS, now_ns=1002 * MS)
    lead.set(cmd(), stamp_ns=1000 * MS, now_ns=1150 * MS)   # the same command, taken late
    assert lead.usual_age_s == pytest.approx(0.002)
    np.testing.assert_allclose(lead.at(1150 * MS).position, [0.1, 0.3])


def test_the_led_set_point_stays_inside_the_position_limits():
    lead = PositionLead(LO, HI, 0.1)
    lead.set(cmd(position=(0.95, -0.9)), stamp_ns=1, now_ns=1)
    np.testing.assert_allclose(lead.at(1 + 100 * MS).position, [1.0, -1.0])


def test_a_command_from_the_future_is_not_moved_backwards():
    lead = PositionLead(LO, HI, 0.1)
    lead.set(cmd(), stamp_ns=2000 * MS, now_ns=1000 * MS)
    np.testing.assert_allclose(lead.at(1000 * MS).position, [0.0, 0.5])


@pytest.mark.parametrize('c,stamp_ns', [(cmd(), 0),
                                        (ActuatorCommand(NAMES, position=np.zeros(2)), 5),
                                        (ActuatorCommand(NAMES, velocity=np.zeros(2)), 5)])
def test_unstamped_or_velocity_less_or_non_position_commands_are_not_led(c, stamp_ns):
    lead = PositionLead(LO, HI, 0.1)
    lead.set(c, stamp_ns=stamp_ns, now_ns=10)
    assert not lead.active and lead.at(10**9) is None


def test_a_zero_lead_is_off_and_a_bad_one_is_refused():
    lead = PositionLead(LO, HI, 0.0)
    lead.set(cmd(), stamp_ns=5, now_ns=5)
    assert not lead.active
    for bad in (-0.1, float('nan'), 2.0):
        with pytest.raises(ValueError, match='max_lead_s'):
            PositionLead(LO, HI, bad)
