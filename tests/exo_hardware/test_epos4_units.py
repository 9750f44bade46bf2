"""EPOS4 unit conversion against hand-written oracles, drive-table loading, error tables."""
import dataclasses
import math
import random

import numpy as np
import pytest

from exo_hardware.epos4 import (Epos4Drive, OperationMode, describe_abort, describe_emcy,
                                load_drive_table, rad_s_to_rpm, rpm_to_rad_s)
from exo_hardware.errors import CommandError, ConfigError

JOINT = Epos4Drive(name='j', node_id=3, mode='CSP', increments_per_rev=4096, gear_ratio=160,
                   nominal_current_a=3.0, torque_constant_nm_per_a=0.05, current_limit_a=9.0,
                   direction=-1, offset=0.25)
CABLE = Epos4Drive(name='c', node_id=4, mode='CST', increments_per_rev=2048, gear_ratio=26,
                   nominal_current_a=2.0, torque_constant_nm_per_a=0.03, current_limit_a=6.0,
                   direction=1, offset=0.4, spool_radius_m=0.015, velocity_exponent=-2)


def test_rpm_rad_s():
    assert rpm_to_rad_s(60.0) == pytest.approx(2 * math.pi, rel=1e-15)
    assert rad_s_to_rpm(math.pi) == pytest.approx(30.0, rel=1e-15)


def test_joint_position_matches_oracle_and_round_trips_exactly():
    rng = random.Random(1)
    for _ in range(500):
        inc = rng.randrange(-2 ** 31, 2 ** 31)
        # oracle: motor turns = inc / cpr; joint angle = direction * 2 pi * turns / gear + offset
        q = -1 * 2 * math.pi * (inc / 4096) / 160 + 0.25
        assert JOINT.from_increments(inc) == pytest.approx(q, abs=1e-9)
        assert JOINT.to_increments(JOINT.from_increments(inc)) == inc
    for q in np.linspace(-3, 3, 101):
        inc = JOINT.to_increments(q)
        assert abs(JOINT.from_increments(inc) - q) <= 0.5 * 2 * math.pi / (4096 * 160) + 1e-12


def test_velocity_and_torque_match_oracle():
    # joint: 1 rad/s at the output = 160 rad/s at the motor = 1527.9 rpm, sign flipped
    assert JOINT.to_velocity_units(1.0) == round(-160 * 60 / (2 * math.pi))
    assert JOINT.from_velocity_units(-1528) == pytest.approx(1528 * 2 * math.pi / 60 / 160)
    # rated torque 3 A * 0.05 N m/A = 0.15 N m = 150000 uNm; 1000 permille = 0.15 * 160 N m
    assert JOINT.rated_torque_unm == 150000
    assert JOINT.from_permille(1000) == pytest.approx(-0.15 * 160)
    assert JOINT.to_permille(-12.0) == 500
    rng = random.Random(2)
    for _ in range(200):
        pm = rng.randrange(-32768, 32768)
        assert JOINT.to_permille(JOINT.from_permille(pm)) == pm
        units = rng.randrange(-10 ** 6, 10 ** 6)
        assert CABLE.to_velocity_units(CABLE.from_velocity_units(units)) == units


def test_cable_signs_pulling_shortens_and_units():
    # motor forward (positive increments) winds the cable in: length decreases by r * angle
    turn = 2048 * 26   # one output turn
    assert CABLE.from_increments(turn) == pytest.approx(0.4 - 2 * math.pi * 0.015)
    # positive tension needs motor torque along +direction; T = tau_m * gear / r
    permille = CABLE.to_permille(10.0)
    tau_motor = permille / 1000 * 2.0 * 0.03
    assert permille > 0 and tau_motor * 26 / 0.015 == pytest.approx(10.0, abs=0.03)
    # velocity unit 0.01 rpm: 0.1 m/s of cable = 0.1/0.015 rad/s * 26 at the motor
    assert CABLE.to_velocity_units(-0.1) == round(0.1 / 0.015 * 26 * 60 / (2 * math.pi) * 100)
    assert CABLE.si_velocity_object == 0xFEB44700
    assert CABLE.current_limit_effort() == pytest.approx(6.0 * 0.03 * 26 / 0.015)


def test_conversion_rejects_non_finite_and_overflow():
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(CommandError, match='j.position'):
            JOINT.to_increments(bad)
    with pytest.raises(CommandError, match='c.effort'):
        CABLE.to_permille(1e6)
    with pytest.raises(CommandError):
        JOINT.to_increments(1e9)


def test_following_window_and_limits_in_increments():
    assert JOINT.following_error_increments() == round(0.05 * 4096 * 160 / (2 * math.pi))
    d = dataclasses.replace(JOINT, position_min=-1.0, position_max=1.0)
    lo, hi = d.software_limits_increments()
    assert lo < hi and lo == d.to_increments(1.0) and hi == d.to_increments(-1.0)


@pytest.mark.parametrize('change,match', [
    (dict(node_id=0), 'node_id'), (dict(node_id=128), 'node_id'), (dict(mode='PVM'), 'mode'),
    (dict(gear_ratio=0.0), 'gear_ratio'), (dict(direction=2), 'direction'),
    (dict(nominal_current_a=math.nan), 'nominal_current_a'),
    (dict(velocity_exponent=1), 'velocity_exponent'),
    (dict(position_min=1.0, position_max=0.0), 'position_min'),
])
def test_bad_drive_entries_raise_config_error(change, match):
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(JOINT, **change)


def test_load_drive_table_checks_keys_and_duplicates():
    entry = dict(name='a', node_id=1, mode='CST', increments_per_rev=4096, gear_ratio=100,
                 nominal_current_a=1, torque_constant_nm_per_a=0.05, current_limit_a=3)
    assert load_drive_table([entry])[0].mode is OperationMode.CST
    with pytest.raises(ConfigError, match='unknown keys'):
        load_drive_table([dict(entry, gear=3)])
    with pytest.raises(ConfigError, match='missing keys'):
        load_drive_table([{k: v for k, v in entry.items() if k != 'gear_ratio'}])
    with pytest.raises(ConfigError, match='duplicate node_id'):
        load_drive_table([entry, dict(entry, name='b')])
    with pytest.raises(ConfigError, match='no drive table'):
        load_drive_table('no_such_robot')


@pytest.mark.parametrize('robot,count,mode', [('industrial6', 6, 'PPM'), ('rehab4', 4, 'CST'),
                                              ('cable4', 6, 'CST')])
def test_shipped_tables_load_and_cover_urdf_limits(robot, count, mode):
    drives = load_drive_table(robot)
    assert len(drives) == count and {d.mode.name for d in drives} == {mode}
    exo_description = pytest.importorskip('exo_description')
    model = exo_description.load_robot(robot)
    if robot == 'cable4':
        assert [d.name for d in drives] == list(model.cable_names)
        for d, t_max in zip(drives, model.tension_max):
            assert d.current_limit_effort() >= t_max
    else:
        assert [d.name for d in drives] == list(model.joint_names)
        for d, lo, hi, eff, vel in zip(drives, model.lower, model.upper, model.effort_limit,
                                       model.velocity_limit):
            assert d.current_limit_effort() >= eff
            assert d.position_min < lo and d.position_max > hi
            assert rpm_to_rad_s(d.max_motor_speed_rpm) / d.gear_ratio >= vel


def test_error_descriptions():
    assert 'Following error (0x8611)' in describe_emcy(0x8611, 0x81)
    assert 'motion' in describe_emcy(0x8611, 0x81)
    assert 'heartbeat' in describe_emcy(0x8130).lower()
    assert 'Sensor error' in describe_emcy(0x7388)
    assert describe_abort(0x06090030) == 'value range of parameter exceeded'
    assert describe_abort(0x0F00FFBE) == 'maxon-specific abort'
