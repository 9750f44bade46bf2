"""Command validation: every malformed command raises CommandError and never reaches a backend."""
from __future__ import annotations

import math

import numpy as np
import pytest

from exo_hardware.backend import ActuatorCommand, ActuatorSample, Backend, BridgeState
from exo_hardware.commands import (CommandGate, CommandLimits, CommandValidator, cable_limits,
                                   joint_limits)
from exo_hardware.errors import CommandError, HardwareError

NAMES = ('j1', 'j2', 'j3')
LIMITS = CommandLimits(names=NAMES, kind='joint', position_min=np.array([-1.0, -2.0, 0.0]),
                       position_max=np.array([1.0, 2.0, 2.5]),
                       velocity_max=np.array([2.0, 3.0, 4.0]),
                       effort_min=-np.array([50.0, 30.0, 10.0]),
                       effort_max=np.array([50.0, 30.0, 10.0]))
CABLES = ('c1', 'c2')
CABLE_LIMITS = CommandLimits(names=CABLES, kind='cable', position_min=-np.full(2, np.inf),
                             position_max=np.full(2, np.inf), velocity_max=np.full(2, np.inf),
                             effort_min=np.zeros(2), effort_max=np.array([100.0, 80.0]))


class RecordingBackend(Backend):
    """A fake backend that records every write (and every other call)."""

    interfaces = frozenset({'position', 'velocity', 'effort'})

    def __init__(self, names=NAMES, state=BridgeState.ENABLED):
        self.names = tuple(names)
        self._state = state
        self.writes = []
        self.calls = []

    def open(self): self.calls.append('open')
    def enable(self): self._state = BridgeState.ENABLED
    def disable(self): self._state = BridgeState.DISABLED
    def quick_stop(self): self._state = BridgeState.QUICK_STOP
    def reset_fault(self): self._state = BridgeState.DISABLED
    def write(self, cmd): self.writes.append(cmd)

    def read(self):
        z = np.zeros(len(self.names))
        return ActuatorSample(self.names, z, z, z, 0.0)

    def poll(self, now_s): return []

    @property
    def state(self): return self._state

    def close(self): self.calls.append('close')


# (description, names, position, velocity, effort, field the error must name)
MALFORMED = [
    ('empty names', [], [], [], [], 'name'),
    ('unknown name', ['j1', 'j2', 'elbow'], [0, 0, 0], [], [], 'name'),
    ('missing name', ['j1', 'j2'], [0, 0], [], [], 'name'),
    ('duplicate name', ['j1', 'j1', 'j3'], [0, 0, 0], [], [], 'name[1]'),
    ('no field given', list(NAMES), [], [], [], 'position/velocity/effort'),
    ('position too short', list(NAMES), [0.0, 0.0], [], [], 'position'),
    ('effort too long', list(NAMES), [], [], [0, 0, 0, 0], 'effort'),
    ('NaN position', list(NAMES), [0.0, math.nan, 0.0], [], [], 'position[1]'),
    ('+inf velocity', list(NAMES), [], [0.0, 0.0, math.inf], [], 'velocity[2]'),
    ('-inf effort', list(NAMES), [], [], [-math.inf, 0, 0], 'effort[0]'),
    ('NaN feed-forward effort', list(NAMES), [0, 0, 0], [], [0, math.nan, 0], 'effort[1]'),
    ('position above upper', list(NAMES), [0.0, 2.1, 0.0], [], [], 'position[j2]'),
    ('position below lower', list(NAMES), [0.0, 0.0, -0.01], [], [], 'position[j3]'),
    ('velocity over limit', list(NAMES), [], [-2.5, 0.0, 0.0], [], 'velocity[j1]'),
    ('effort over limit', list(NAMES), [], [], [0.0, 0.0, 10.5], 'effort[j3]'),
    ('reordered, out of range', ['j3', 'j1', 'j2'], [3.0, 0.0, 0.0], [], [], 'position[j3]'),
    ('non-string name', ['j1', 2, 'j3'], [0, 0, 0], [], [], 'name[1]'),
]


@pytest.mark.parametrize('what,names,pos,vel,eff,field', MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_joint_command_is_rejected_naming_the_field(what, names, pos, vel, eff, field):
    with pytest.raises(CommandError) as info:
        CommandValidator(LIMITS).validate(names, pos, vel, eff)
    assert info.value.field == field
    assert isinstance(info.value, ValueError) and isinstance(info.value, HardwareError)


@pytest.mark.parametrize('what,names,pos,vel,eff,field', MALFORMED, ids=[m[0] for m in MALFORMED])
def test_rejected_command_never_reaches_the_backend(what, names, pos, vel, eff, field):
    backend = RecordingBackend()
    gate = CommandGate(CommandValidator(LIMITS), backend)
    with pytest.raises(CommandError):
        gate.submit(names, pos, vel, eff)
    assert backend.writes == []
    assert (gate.rejected, gate.accepted) == (1, 0)


def test_out_of_range_error_names_the_bound():
    with pytest.raises(CommandError, match=r'position\[j2\].*2\.1.*bound \[-2, 2\]') as info:
        CommandValidator(LIMITS).validate(NAMES, [0.0, 2.1, 0.0])
    assert info.value.bound == '[-2, 2]'


def test_valid_command_is_reordered_by_name_and_written_once():
    backend = RecordingBackend()
    gate = CommandGate(CommandValidator(LIMITS), backend)
    cmd = gate.submit(['j3', 'j1', 'j2'], position=[2.0, 0.5, -1.5], velocity=[0.1, 0.2, 0.3])
    assert backend.writes == [cmd]
    np.testing.assert_array_equal(cmd.position, [0.5, -1.5, 2.0])
    np.testing.assert_array_equal(cmd.velocity, [0.2, 0.3, 0.1])
    assert cmd.effort is None and cmd.interface == 'position' and cmd.names == NAMES


def test_limits_themselves_are_accepted():
    cmd = CommandValidator(LIMITS).validate(NAMES, LIMITS.position_max, -LIMITS.velocity_max,
                                            LIMITS.effort_min)
    np.testing.assert_array_equal(cmd.position, LIMITS.position_max)


def test_commands_are_ignored_unless_enabled():
    for state in (BridgeState.DISABLED, BridgeState.QUICK_STOP, BridgeState.FAULT):
        backend = RecordingBackend(state=state)
        gate = CommandGate(CommandValidator(LIMITS), backend)
        assert gate.submit(NAMES, effort=[1.0, 2.0, 3.0]) is None
        assert backend.writes == [] and gate.ignored == 1
        np.testing.assert_array_equal(gate.last_ignored.effort, [1.0, 2.0, 3.0])


def test_interface_the_backend_does_not_follow_is_rejected():
    validator = CommandValidator(LIMITS, interfaces={'effort'})
    with pytest.raises(CommandError, match='does not follow position') as info:
        validator.validate(NAMES, position=[0, 0, 0])
    assert info.value.field == 'position'
    assert validator.validate(NAMES, effort=[1, 2, 3]).interface == 'effort'


def test_position_command_carries_velocity_and_effort_feed_forward_to_a_position_backend():
    backend = RecordingBackend()
    backend.interfaces = frozenset({'position'})          # e.g. EPOS4s in PPM or CSP
    gate = CommandGate(CommandValidator(LIMITS, backend.interfaces), backend)
    cmd = gate.submit(['j2', 'j3', 'j1'], position=[-1.5, 2.0, 0.5], velocity=[0.3, -0.1, 0.2],
                      effort=[1.0, 2.0, 3.0])
    assert cmd.interface == 'position' and backend.writes == [cmd]
    np.testing.assert_array_equal(cmd.position, [0.5, -1.5, 2.0])
    np.testing.assert_array_equal(cmd.velocity, [0.2, 0.3, -0.1])
    np.testing.assert_array_equal(cmd.effort, [3.0, 1.0, 2.0])


def test_velocity_command_carries_effort_feed_forward_to_a_velocity_backend():
    cmd = CommandValidator(LIMITS, {'velocity'}).validate(NAMES, velocity=[0.1, 0.2, 0.3],
                                                          effort=[1.0, 0.0, -1.0])
    assert cmd.interface == 'velocity' and cmd.position is None
    np.testing.assert_array_equal(cmd.effort, [1.0, 0.0, -1.0])


# (description, interfaces, position, velocity, effort, field the error must name)
NOT_FOLLOWED_OR_BAD_FEED_FORWARD = [
    ('velocity only to a position backend', {'position'}, [], [0.1, 0.0, 0.0], [], 'velocity'),
    ('velocity + effort to a position backend', {'position'}, [], [0.1, 0, 0], [1, 0, 0],
     'velocity'),
    ('effort only to a position backend', {'position'}, [], [], [1.0, 0.0, 0.0], 'effort'),
    ('position + effort to a torque backend', {'effort'}, [0, 0, 0], [], [1, 0, 0], 'position'),
    ('NaN velocity feed-forward', {'position'}, [0, 0, 0], [0.0, math.nan, 0.0], [],
     'velocity[1]'),
    ('inf effort feed-forward', {'position'}, [0, 0, 0], [], [0.0, 0.0, math.inf], 'effort[2]'),
    ('velocity feed-forward over limit', {'position'}, [0, 0, 0], [2.5, 0.0, 0.0], [],
     'velocity[j1]'),
    ('effort feed-forward over limit', {'position'}, [0, 0, 0], [0, 0, 0], [0.0, 0.0, -10.5],
     'effort[j3]'),
    ('velocity feed-forward too short', {'position'}, [0, 0, 0], [0.0, 0.0], [], 'velocity'),
    ('position out of range with feed-forward', {'position'}, [0.0, 2.1, 0.0], [0, 0, 0], [],
     'position[j2]'),
]


@pytest.mark.parametrize('what,interfaces,pos,vel,eff,field', NOT_FOLLOWED_OR_BAD_FEED_FORWARD,
                         ids=[m[0] for m in NOT_FOLLOWED_OR_BAD_FEED_FORWARD])
def test_unfollowed_interface_or_bad_feed_forward_never_reaches_the_backend(
        what, interfaces, pos, vel, eff, field):
    backend = RecordingBackend()
    backend.interfaces = frozenset(interfaces)
    gate = CommandGate(CommandValidator(LIMITS, interfaces), backend)
    with pytest.raises(CommandError) as info:
        gate.submit(NAMES, pos, vel, eff)
    assert info.value.field == field
    assert backend.writes == [] and (gate.rejected, gate.accepted) == (1, 0)


@pytest.mark.parametrize('pos,vel,eff,field', [
    ([], [], [-0.1, 5.0], 'effort[c1]'),          # cables only pull
    ([], [], [10.0, 80.5], 'effort[c2]'),         # above tension_max
    ([0.3, 0.3], [], [], 'position'),             # cables take tension only
    ([], [0.0, 0.0], [], 'velocity'),
    ([0.3, 0.3], [], [5.0, 5.0], 'position'),     # not even with a tension alongside
    ([], [0.0, 0.0], [5.0, 5.0], 'velocity'),
    ([], [], [math.nan, 1.0], 'effort[0]'),
])
def test_malformed_cable_command_is_rejected(pos, vel, eff, field):
    with pytest.raises(CommandError) as info:
        CommandValidator(CABLE_LIMITS).validate(CABLES, pos, vel, eff)
    assert info.value.field == field


def test_cable_command_within_zero_and_tension_max_is_accepted():
    cmd = CommandValidator(CABLE_LIMITS).validate(['c2', 'c1'], effort=[80.0, 0.0])
    np.testing.assert_array_equal(cmd.effort, [0.0, 80.0])


@pytest.mark.parametrize('robot_name', ['industrial6', 'rehab4'])
def test_joint_limits_come_from_the_urdf(robot_name):
    exo_description = pytest.importorskip('exo_description')
    robot = exo_description.load_robot(robot_name)
    lim = joint_limits(robot)
    assert lim.names == tuple(robot.joint_names)
    np.testing.assert_array_equal(lim.position_max, robot.upper)
    validator = CommandValidator(lim)
    mid = 0.5 * (robot.lower + robot.upper)
    assert validator.validate(robot.joint_names, position=mid).names == lim.names
    above = mid.copy()
    above[-1] = robot.upper[-1] + 0.01
    with pytest.raises(CommandError, match=robot.joint_names[-1]):
        validator.validate(robot.joint_names, position=above)
    with pytest.raises(CommandError, match='effort'):
        validator.validate(robot.joint_names, effort=1.01 * robot.effort_limit)


def test_cable_limits_come_from_the_geometry():
    exo_description = pytest.importorskip('exo_description')
    robot = exo_description.load_robot('cable4')
    lim = cable_limits(robot)
    assert lim.names == tuple(robot.cable_names) and lim.kind == 'cable'
    np.testing.assert_array_equal(lim.effort_max, robot.tension_max)
    with pytest.raises(CommandError):
        CommandValidator(lim).validate(robot.cable_names, effort=robot.tension_max * 1.01)


def test_gate_refuses_a_validator_for_other_actuators():
    with pytest.raises(ValueError, match='differ'):
        CommandGate(CommandValidator(LIMITS), RecordingBackend(names=('a', 'b', 'c')))


def test_actuator_command_interface_follows_the_filled_fields():
    z = np.zeros(3)
    assert ActuatorCommand(NAMES, position=z, effort=z).interface == 'position'
    assert ActuatorCommand(NAMES, velocity=z, effort=z).interface == 'velocity'
    assert ActuatorCommand(NAMES, effort=z).interface == 'effort'


def test_gate_check_then_apply_counts_rejected_ignored_and_accepted():
    from exo_hardware.backend import BridgeState
    from exo_hardware.commands import CommandGate, CommandValidator, joint_limits
    from exo_description import load_robot
    robot = load_robot('rehab4')

    class Backend:
        names = tuple(robot.joint_names)
        state = BridgeState.DISABLED
        written = []

        def write(self, cmd):
            self.written.append(cmd)
    backend = Backend()
    gate = CommandGate(CommandValidator(joint_limits(robot)), backend)
    with pytest.raises(CommandError):
        gate.check(robot.joint_names, effort=[0.0, float('nan'), 0.0, 0.0])
    cmd = gate.check(robot.joint_names, effort=[0.0, 1.0, 0.0, 0.0])
    assert gate.rejected == 1 and not backend.written
    assert gate.apply(cmd) is None and gate.ignored == 1 and gate.last_ignored is cmd
    backend.state = BridgeState.ENABLED
    assert gate.apply(cmd) is cmd and backend.written == [cmd] and gate.accepted == 1
