"""The backend contract, checked on every backend that runs here (sim; CAN once available)."""
from __future__ import annotations

import numpy as np
import pytest
from exo_description import load_robot

from exo_hardware.backend import (COMMAND_FIELDS, ActuatorCommand, ActuatorSample, Backend,
                                  BridgeState)
from exo_hardware.errors import (BridgeStateError, CommandError, DriveTimeoutError,
                                 HardwareError, SdoAbortError)
from exo_hardware.sim import SimBackend


def sim_rehab4():
    robot = load_robot('rehab4')
    return SimBackend(robot, initial_positions=0.5 * (robot.lower + robot.upper))


def sim_cable4():
    robot = load_robot('cable4')
    return SimBackend(robot, initial_positions=0.5 * (robot.lower + robot.upper))


BACKENDS = [sim_rehab4, sim_cable4]


@pytest.fixture(params=BACKENDS, ids=lambda f: f.__name__)
def backend(request):
    b = request.param()
    yield b
    b.close()


def test_open_ends_disabled_and_read_matches_names(backend):
    backend.open()
    assert backend.state is BridgeState.DISABLED
    s = backend.read()
    assert isinstance(s, ActuatorSample) and s.names == backend.names
    for arr in (s.position, s.velocity, s.effort):
        assert arr.shape == (len(backend.names),) and np.all(np.isfinite(arr))
    assert backend.interfaces <= set(COMMAND_FIELDS)


def test_write_is_discarded_unless_enabled(backend):
    backend.open()
    before = backend.read_joints() or backend.read()
    effort = np.full(len(backend.names), 5.0)
    backend.write(ActuatorCommand(backend.names, effort=effort))
    for k in range(20):
        backend.poll(10.0 + 0.01 * k)
    after = backend.read_joints() or backend.read()
    np.testing.assert_array_equal(after.position, before.position)


def test_state_machine_enable_quick_stop_disable(backend):
    backend.open()
    backend.enable()
    assert backend.state is BridgeState.ENABLED
    backend.quick_stop()
    assert backend.state is BridgeState.QUICK_STOP
    backend.enable()
    assert backend.state is BridgeState.ENABLED
    backend.disable()
    assert backend.state is BridgeState.DISABLED
    backend.reset_fault()   # no fault: a no-op
    assert backend.state is BridgeState.DISABLED


def test_poll_returns_statuses(backend):
    backend.open()
    statuses = backend.poll(1.0) + backend.poll(1.01)
    assert statuses and all(s.name for s in statuses)


def test_close_is_idempotent_and_context_manager_closes(backend):
    with backend as b:
        b.enable()
        assert b.state is BridgeState.ENABLED
    assert backend.state is BridgeState.DISABLED
    backend.close()
    assert backend.state is BridgeState.DISABLED


def test_read_joints_defaults_to_read_for_joint_actuators():
    class Joints(Backend):
        names = ('a', 'b')
        def open(self): pass
        def enable(self): pass
        def disable(self): pass
        def quick_stop(self): pass
        def reset_fault(self): pass
        def write(self, cmd): pass
        def read(self):
            return ActuatorSample(self.names, np.ones(2), np.zeros(2), np.zeros(2), 1.0)
        def poll(self, now_s): return []
        state = property(lambda self: BridgeState.DISABLED)
        def close(self): pass

    b = Joints()
    assert b.joint_names == b.names and b.read_joints().stamp_s == 1.0
    with pytest.raises(TypeError):
        Backend()


def test_errors_carry_their_context():
    err = SdoAbortError('write refused', drive='joint_1', index=0x60C2, subindex=1,
                        abort_code=0x06090030)
    assert 'joint_1' in str(err) and '0x60C2:01' in str(err) and '0x06090030' in str(err)
    assert isinstance(err, HardwareError)
    tmo = DriveTimeoutError('enable', drive='elbow', state='SWITCH_ON_DISABLED')
    assert isinstance(tmo, TimeoutError) and 'SWITCH_ON_DISABLED' in str(tmo)
    cmd = CommandError('position[elbow]', 'out of range', '[0, 2.3]')
    assert isinstance(cmd, ValueError) and cmd.bound == '[0, 2.3]'
    assert issubclass(BridgeStateError, HardwareError)
