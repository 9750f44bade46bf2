"""Command watchdog: trips once after `timeout_s` of silence, holding per the last interface."""
from __future__ import annotations

import pytest

from exo_hardware.watchdog import CommandWatchdog


def test_not_armed_before_the_first_command():
    wd = CommandWatchdog(0.2)
    assert wd.check(100.0) is None and not wd.armed


def test_trips_once_after_the_timeout_with_the_interface_hold():
    wd = CommandWatchdog(0.2)
    wd.feed(10.0, 'effort')
    assert wd.check(10.2) is None
    trip = wd.check(10.21)
    assert trip is not None and trip.action == 'quick stop' and trip.interface == 'effort'
    assert trip.silence_s == pytest.approx(0.21)
    assert wd.check(11.0) is None and wd.trips == 1


@pytest.mark.parametrize('interface,action', [('position', 'hold last position'),
                                              ('velocity', 'zero velocity'),
                                              ('effort', 'quick stop')])
def test_hold_depends_on_the_last_interface(interface, action):
    wd = CommandWatchdog(0.1)
    wd.feed(0.0, interface)
    assert wd.check(0.2).action == action


def test_feeding_keeps_it_quiet_and_disarm_forgets():
    wd = CommandWatchdog(0.1)
    for k in range(100):
        wd.feed(k * 0.05, 'position')
        assert wd.check(k * 0.05 + 0.09) is None
    wd.disarm()
    assert wd.check(1e6) is None


@pytest.mark.parametrize('bad', [0.0, -1.0, float('nan'), float('inf')])
def test_timeout_must_be_positive_and_finite(bad):
    with pytest.raises(ValueError):
        CommandWatchdog(bad)


@pytest.mark.parametrize('timeout_s,period_s,phase_s', [(0.25, 0.01, 0.0), (0.25, 0.01, 0.0037),
                                                        (0.1, 0.02, 0.013), (0.3, 0.004, 0.001),
                                                        (0.05, 0.05, 0.02)])
def test_checked_every_cycle_it_trips_within_timeout_plus_one_cycle(timeout_s, period_s, phase_s):
    wd = CommandWatchdog(timeout_s)
    fed = 5.0 + phase_s
    wd.feed(fed, 'effort')
    k = 0
    while True:
        now = 5.0 + k * period_s
        trip = wd.check(now)
        if trip is not None:
            break
        k += 1
    assert timeout_s < now - fed <= timeout_s + period_s + 1e-12
    assert trip.silence_s == pytest.approx(now - fed)


def test_command_deadline_counts_from_the_stamp_else_the_arrival():
    from exo_hardware.watchdog import CommandDeadline, default_deadline_s
    assert default_deadline_s(0.01) == pytest.approx(0.05)
    assert default_deadline_s(0.02) == pytest.approx(0.1)
    d = CommandDeadline(0.05)
    born = d.born_ns(stamp_ns=1_000_000_000, arrival_ns=1_020_000_000)
    assert born == 1_000_000_000
    assert not d.expired(born, 1_050_000_000) and d.expired(born, 1_050_000_001)
    assert d.born_ns(0, 7) == 7                              # no stamp: from the arrival
    assert d.born_ns(5_000_000_000, 1_000_000_000) == 1_000_000_000   # stamp from the future
    with pytest.raises(ValueError, match='deadline_s'):
        CommandDeadline(0.0)
