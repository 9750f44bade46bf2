"""CanBackend against emulated EPOS4s on python-can's virtual bus (the Done-when items)."""
import dataclasses
import itertools
import threading
import time

import numpy as np
import pytest

from exo_hardware.backend import ActuatorCommand, BridgeState
from exo_hardware.can_backend import CanBackend
from exo_hardware.cia402 import State
from exo_hardware.emulator import DriveFaults, EmulatedBus
from exo_hardware.epos4 import load_drive_table
from exo_hardware.errors import BridgeStateError, CommandError, ConfigError, HardwareError, \
    SdoAbortError

_ids = itertools.count()
SIX = load_drive_table('industrial6')
QSA, SOD, OPEN = State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, State.OPERATION_ENABLED


def channel() -> str:
    return f'can_backend_test_{next(_ids)}'


def wait_for(cond, timeout_s=10.0, what='condition', poll=None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if poll is not None:
            poll()
        if cond():
            return
        time.sleep(0.005)
    raise AssertionError(f'timed out waiting for {what}')


def six(mode: str):
    return [dataclasses.replace(d, mode=mode) for d in SIX]


def states(backend):
    return [e.state for e in backend.emulator.drives]


@pytest.fixture
def make():
    made = []

    def build(drives=None, **kw):
        kw.setdefault('cycle_hz', 100.0)
        kw.setdefault('heartbeat_ms', 100)
        backend = CanBackend(drives or six('CST'), channel=channel(), emulate=True, **kw)
        made.append(backend)
        backend.open()
        return backend
    yield build
    for backend in made:
        backend.close()


@pytest.mark.parametrize('mode', ['PPM', 'CSP', 'CSV', 'CST'])
def test_six_drives_power_on_to_enabled_and_back_in_each_mode(make, mode):
    backend = make(six(mode))
    assert backend.state == BridgeState.DISABLED
    assert all(s == SOD for s in states(backend))
    assert all(e.nmt_state == 0x05 and e.mode.name == mode for e in backend.emulator.drives)
    backend.enable()
    assert backend.state == BridgeState.ENABLED
    assert all(s == OPEN for s in states(backend))
    backend.disable()
    assert backend.state == BridgeState.DISABLED
    assert all(s == SOD for s in states(backend))


def test_drives_on_separate_networks_each_work(make):
    backend = make(emulator_options={'separate_networks': True})
    assert len(backend.emulator._groups) == 6
    backend.enable()
    backend.write(ActuatorCommand(backend.names, effort=np.full(6, 1.0)))
    wait_for(lambda: np.all(backend.read().velocity > 0.1), what='motion')
    backend.disable()
    assert all(s == SOD for s in states(backend))


def test_sdo_configuration_reads_back_from_every_drive(make):
    backend = make(six('CSP'), cycle_hz=250.0)
    for emulated in backend.emulator.drives:
        written = backend.configuration[emulated.drive.name]
        assert len(written) > 30
        for (index, sub), value in written.items():
            assert emulated.get(index, sub) == value, f'0x{index:04X}:{sub:02X}'
        d = emulated.drive
        assert emulated.get(0x60C2, 1) == 4 and emulated.get(0x60C2, 2) == -3     # 250 Hz
        assert emulated.get(0x1016, 1) == (0x7F << 16) | 300
        assert emulated.get(0x1017) == 100
        assert emulated.get(0x6065) == d.following_error_increments()
        assert emulated.get(0x6076) == d.rated_torque_unm
        for n in (2, 3):                                  # unused RPDOs invalid
            assert emulated.get(0x1400 + n, 1) & 0x80000000
        assert emulated.get(0x1400, 1) == 0x200 + d.node_id and emulated.get(0x1400, 2) == 1
        # CSP: RPDO2 carries the velocity offset 0x60B1 (32 bits), synchronous
        assert emulated.get(0x1401, 1) == 0x300 + d.node_id and emulated.get(0x1401, 2) == 1
        assert emulated.get(0x1601, 0) == 1 and emulated.get(0x1601, 1) == 0x60B10020


def test_csp_positions_arrive_unchanged_in_drive_units(make):
    backend = make(six('CSP'))
    backend.enable()
    for e in backend.emulator.drives:
        e.record_rpdos = True
    rng = np.random.default_rng(4)
    start = backend.read().position
    sent = []
    for k in range(20):
        q = start + 0.002 * k + rng.uniform(-1e-3, 1e-3, 6)
        backend.write(ActuatorCommand(backend.names, position=q))
        sent.append([d.to_increments(v) for d, v in zip(backend.drives, q)])
        time.sleep(0.012)
    final = sent[-1]
    wait_for(lambda: [e.get(0x6064) for e in backend.emulator.drives] == final,
             what='final positions')
    for i, e in enumerate(backend.emulator.drives):
        received = [r[1][0x607A] for r in e.received if 0x607A in r[1]]
        commanded = {s[i] for s in sent}
        assert set(received) - {received[0]} <= commanded   # nothing but what was commanded
        assert received[-1] == final[i]
    sample = backend.read()
    expected = [d.from_increments(v) for d, v in zip(backend.drives, final)]
    assert np.array_equal(sample.position, expected)


def test_a_csp_set_point_that_jumps_reaches_the_drive_at_the_velocity_limit(make):
    """A set-point 0.2 rad away (a writer that stalled while SYNC went on) is sent to the drive
    in steps of at most 0.9 velocity_limit x period, from the measured position; small steps pass
    unchanged. Without velocity_limit the jump goes out in one cycle (the old behaviour)."""
    limit = np.full(6, 1.0)                                   # [rad/s]
    backend = make(six('CSP'), velocity_limit=limit.tolist())
    backend.enable()
    for e in backend.emulator.drives:
        e.record_rpdos = True
    start = backend.read().position
    target = start + 0.2
    backend.write(ActuatorCommand(backend.names, position=target))
    want = [d.to_increments(v) for d, v in zip(backend.drives, target)]
    wait_for(lambda: [e.get(0x607A) for e in backend.emulator.drives] == want, timeout_s=20.0,
             what='the far set-point reached')
    for i, (d, e) in enumerate(zip(backend.drives, backend.emulator.drives)):
        received = [r[1][0x607A] for r in e.received if 0x607A in r[1]]
        steps = np.abs(np.diff(received)) / abs(d.increments_per_output_unit())
        assert steps.max() <= 0.9 * limit[i] * backend.period_s * (1 + 1e-6)
        assert len(steps) >= 0.2 / (0.9 * limit[i] * backend.period_s) - 1      # about 22 cycles
        assert abs(d.from_increments(received[0]) - start[i]) <= limit[i] * backend.period_s
    assert all(a.slewed_cycles >= 21 for a in backend.axes)
    # a motion within the limit is sent as commanded
    before = [len(e.received) for e in backend.emulator.drives]
    q = target.copy()
    for k in range(10):
        q = q + 0.005                                          # 0.5 rad/s at 100 Hz
        backend.write(ActuatorCommand(backend.names, position=q))
        time.sleep(0.012)
    final = [d.to_increments(v) for d, v in zip(backend.drives, q)]
    wait_for(lambda: [e.get(0x607A) for e in backend.emulator.drives] == final,
             what='small steps through')
    for i, e in enumerate(backend.emulator.drives):
        received = [r[1][0x607A] for r in e.received[before[i]:] if 0x607A in r[1]]
        steps = np.abs(np.diff(received)) / abs(backend.drives[i].increments_per_output_unit())
        assert steps.max() <= 0.0051


def test_csp_without_velocity_limit_sends_a_jump_at_once(make):
    backend = make(six('CSP'))
    backend.enable()
    for e in backend.emulator.drives:
        e.record_rpdos = True
    target = backend.read().position + 0.2
    backend.write(ActuatorCommand(backend.names, position=target))
    want = [d.to_increments(v) for d, v in zip(backend.drives, target)]
    wait_for(lambda: [e.get(0x607A) for e in backend.emulator.drives] == want,
             what='the set-point')
    e = backend.emulator.drives[0]
    received = [r[1][0x607A] for r in e.received if 0x607A in r[1]]
    assert want[0] in received and len(set(received)) <= 2


def test_a_bad_velocity_limit_is_refused():
    for bad in ([1.0] * 5, [1.0] * 5 + [0.0], [1.0] * 5 + [float('nan')]):
        with pytest.raises(ConfigError, match='velocity_limit'):
            CanBackend(six('CSP'), channel=channel(), emulate=True, velocity_limit=bad)


def test_csp_feed_forward_arrives_as_velocity_and_torque_offsets(make):
    backend = make(six('CSP'))
    assert backend.interfaces == frozenset({'position'})
    backend.enable()
    q = backend.read().position + 0.01
    v = np.array([0.2, -0.3, 0.1, 0.5, -0.05, 0.25])
    tau = np.array([1.0, -2.0, 0.5, 0.0, 0.3, -0.1])
    backend.write(ActuatorCommand(backend.names, position=q, velocity=v, effort=tau))
    want = [(d.to_increments(a), d.to_velocity_units(b), d.to_permille(c))
            for d, a, b, c in zip(backend.drives, q, v, tau)]
    assert all(w[1] != 0 for w in want)
    wait_for(lambda: [(e.get(0x607A), e.get(0x60B1), e.get(0x60B2))
                      for e in backend.emulator.drives] == want, what='set-point and offsets')
    backend.write(ActuatorCommand(backend.names, position=q))      # no feed-forward: zero
    wait_for(lambda: all(e.get(0x60B1) == 0 and e.get(0x60B2) == 0
                         for e in backend.emulator.drives), what='offsets back to zero')


@pytest.mark.parametrize('mode', ['PPM', 'CSP'])
def test_emulated_drives_start_at_the_initial_positions_through_offset_and_increments(
        make, mode):
    drives = six(mode)
    drives[1] = dataclasses.replace(drives[1], offset=0.3, direction=-1)
    q0 = np.array([0.47, 0.63, 0.0, 1.26, -0.63, 0.94])
    backend = make(drives, emulator_options={'initial_positions': list(q0)})
    for d, e, q in zip(drives, backend.emulator.drives, q0):
        assert e.get(0x6064) == d.to_increments(q)        # encoder after homing there
    np.testing.assert_allclose(backend.read().position, q0,
                               atol=max(1.0 / abs(d.increments_per_output_unit())
                                        for d in drives))
    backend.enable()                                      # holds where it is: no jump
    time.sleep(0.1)
    np.testing.assert_allclose([e.position for e in backend.emulator.drives], q0, atol=1e-4)


def test_emulator_refuses_initial_positions_of_the_wrong_length():
    with pytest.raises(ConfigError, match='initial_positions has 2 values'):
        EmulatedBus(SIX, channel=channel(), initial_positions=[0.0, 0.1])


def test_cst_torque_moves_emulated_arm_as_the_sim_loopback_would(make):
    exo_description = pytest.importorskip('exo_description')
    from exo_hardware.sim import SimBackend, SimConfig
    robot = exo_description.load_robot('rehab4')
    q0 = np.array([-0.4, 0.6, 0.2, 1.0])
    config = SimConfig(damping=0.5, coulomb=0.0)
    coupled = SimBackend(robot, config, initial_positions=q0)
    coupled.open()
    log = []
    lock, running = threading.Lock(), [True]

    def dynamics(dt, effort):
        # under a lock, so the test's stop never lands in the middle of a step
        with lock:
            if running[0] and coupled.state == BridgeState.ENABLED:
                coupled.write(ActuatorCommand(coupled.names, effort=effort))
                coupled.step(dt)
                log.append((dt, effort.copy()))
            return coupled.q.copy(), coupled.v.copy()

    drives = load_drive_table('rehab4')
    backend = make(drives, emulator_options={'dynamics': dynamics})
    tau = robot.gravity_torque(q0) + np.array([3.0, -2.0, 1.5, 2.0])
    backend.enable()
    coupled.enable()
    for _ in range(40):
        backend.write(ActuatorCommand(backend.names, effort=tau))
        time.sleep(0.01)
    with lock:
        running[0] = False
    coupled.disable()
    backend.disable()
    # the torque the emulated drives applied is the command, to one per-mille step
    applied = np.array([e for dt, e in log if np.any(e)])
    quantum = np.array([1.0 / d.permille_per_output_unit() for d in drives])
    assert len(applied) > 10 and np.all(np.abs(applied - tau) <= quantum / 2 + 1e-12)
    # replaying the same time steps with the commanded torque in a fresh sim gives the same arm
    oracle = SimBackend(robot, config, initial_positions=q0)
    oracle.open()
    oracle.enable()
    for dt, effort in log:                      # exactly the steps and torques applied
        oracle.write(ActuatorCommand(oracle.names, effort=effort))
        oracle.step(dt)
    moved = coupled.q - q0
    assert np.max(np.abs(moved)) > 0.02
    assert np.allclose(coupled.q, oracle.q, atol=2e-3)
    sample = backend.read()
    assert np.allclose(sample.position, coupled.q, atol=1e-4)


def test_ppm_streaming_handshake_reaches_each_set_point(make):
    backend = make(six('PPM')[:2])
    backend.enable()
    start = backend.read().position
    accepted = []
    for k in range(1, 9):                              # 20 Hz set-point stream
        target = start + 0.02 * k
        backend.write(ActuatorCommand(backend.names, position=target))
        time.sleep(0.05)
        accepted.append(backend.emulator.drives[0]._ppm_target)
    final = [d.to_increments(v) for d, v in zip(backend.drives, start + 0.16)]
    wait_for(lambda: [e.get(0x6064) for e in backend.emulator.drives] == final, what='target')
    assert len({a for a in accepted if a is not None}) >= 4     # several set-points taken


def test_emcy_quick_stops_all_axes_with_decoded_diagnostics(make):
    backend = make()
    backend.enable()
    backend.write(ActuatorCommand(backend.names, effort=np.full(6, 1.0)))
    backend.poll(time.monotonic())
    backend.emulator['joint_3'].inject_emcy(0x2310)
    statuses = []
    wait_for(lambda: states(backend)[2] == State.FAULT and all(
        s == QSA for i, s in enumerate(states(backend)) if i != 2), what='quick stop',
        poll=lambda: statuses.extend(backend.poll(time.monotonic())))
    assert backend.state == BridgeState.FAULT
    emcy = [s for s in statuses if s.name == 'can/joint_3' and 'EMCY' in s.message]
    assert emcy and 'Overcurrent error (0x2310)' in emcy[0].message
    assert emcy[0].level >= 2 and emcy[0].values['emcy'] == '0x2310'
    with pytest.raises(BridgeStateError, match='reset_fault'):
        backend.enable()


def test_heartbeat_loss_quick_stops_all_axes_within_three_periods(make):
    # Latency is counted in SYNC cycles of the bus (10 ms each): a stall of this whole
    # process (VM) stops the bus too, so cycles measure the bridge, wall time the machine.
    backend = make(heartbeat_ms=200)
    backend.enable()
    lost = backend.emulator['joint_2']
    axis = backend.axes[1]
    sync_at_silence = backend.emulator.sync_count
    silence_s = time.monotonic()
    lost.faults.silent = True
    wait_for(lambda: all(s == QSA for i, s in enumerate(states(backend)) if i != 1),
             what='quick stop of the other axes')
    cycles = backend.emulator.sync_count - sync_at_silence
    wall_s = time.monotonic() - silence_s
    assert backend.state == BridgeState.FAULT and axis.lost
    assert cycles * 0.01 < 3 * 0.2, f'{cycles=} ({wall_s=:.3f})'
    assert 'heartbeat lost' in backend.fault_reason
    # once the drive answers again, reset_fault re-boots it; enable then works
    lost.faults.silent = False
    backend.reset_fault()
    assert backend.state == BridgeState.DISABLED and all(s == SOD for s in states(backend))
    backend.enable()
    assert backend.state == BridgeState.ENABLED


def test_drive_booting_in_fault_latches_fault_until_reset(make):
    backend = make(six('CST')[:3], emulator_options={'boot_fault': {'joint_2': 0x3220}})
    assert backend.state == BridgeState.FAULT
    assert 'joint_2' in backend.fault_reason and 'Undervoltage' in backend.fault_reason
    assert states(backend) == [SOD, State.FAULT, SOD]
    with pytest.raises(BridgeStateError):
        backend.enable()
    backend.reset_fault()
    assert backend.state == BridgeState.DISABLED and states(backend) == [SOD] * 3
    backend.enable()
    assert states(backend) == [OPEN] * 3


def test_cable_backend_reports_cables_not_joints(make):
    backend = make(load_drive_table('cable4'))
    assert backend.read_joints() is None
    backend.enable()
    with pytest.raises(CommandError, match='tension'):
        backend.write(ActuatorCommand(backend.names, effort=np.array([-1.0] + [5.0] * 5)))
    backend.write(ActuatorCommand(backend.names, effort=np.full(6, 20.0)))
    start = backend.read().position
    wait_for(lambda: np.all(backend.read().position < start - 1e-3), what='cables wind in')
    assert np.allclose(backend.read().effort, 20.0, atol=0.2)


def test_sdo_abort_during_boot_names_the_object():
    refusal = DriveFaults(sdo_refusals={(0x6065, 0): (0x06090030, 'write')})
    backend = CanBackend(six('CST'), channel=channel(), emulate=True,
                         emulator_options={'faults': {'joint_4': refusal}})
    with pytest.raises(SdoAbortError) as err:
        backend.open()
    text = str(err.value)
    assert 'joint_4' in text and '0x6065:00' in text and 'Following error window' in text
    assert 'value range of parameter exceeded' in text and err.value.abort_code == 0x06090030
    assert backend.network is None                    # bus released
    backend.close()


def test_identity_mismatch_refuses_to_boot():
    drives = six('CST')[:2]
    drives[1] = dataclasses.replace(drives[1], product_code=0x12345678)
    backend = CanBackend(drives, channel=channel(), emulate=True)
    with pytest.raises(HardwareError, match=r'joint_2: identity 0x1018:02 product code'):
        backend.open()
    backend.close()


def test_fault_means_no_motion_until_reset_fault_and_enable(make):
    backend = make()
    backend.enable()
    push = ActuatorCommand(backend.names, effort=np.full(6, 2.0))
    backend.write(push)
    time.sleep(0.1)
    backend.emulator['joint_1'].faults.position_disturbance = 0.0
    backend.emulator['joint_1'].inject_emcy(0x8611)
    wait_for(lambda: backend.state == BridgeState.FAULT and all(
        s in (QSA, State.FAULT) for s in states(backend)), what='stop')
    wait_for(lambda: all(abs(e.velocity) < 1e-9 for e in backend.emulator.drives),
             what='standstill')

    def still(seconds):
        before = [e.position for e in backend.emulator.drives]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            backend.write(push)
            time.sleep(0.01)
        return [e.position for e in backend.emulator.drives] == before

    assert still(0.2)
    backend.reset_fault()
    assert backend.state == BridgeState.DISABLED
    assert still(0.2)
    backend.enable()
    backend.write(push)
    wait_for(lambda: all(abs(e.velocity) > 0.1 for e in backend.emulator.drives), what='motion')


def test_write_checks_names_and_mode_fields(make):
    backend = make(six('CST')[:2])
    backend.enable()
    with pytest.raises(CommandError, match='names'):
        backend.write(ActuatorCommand(('joint_2', 'joint_1'), effort=np.zeros(2)))
    with pytest.raises(CommandError, match='effort'):
        backend.write(ActuatorCommand(backend.names, position=np.zeros(2)))
    with pytest.raises(CommandError, match='joint_1.effort'):
        backend.write(ActuatorCommand(backend.names, effort=np.array([1e6, 0.0])))
    assert backend.interfaces == frozenset({'effort'})


def test_close_brings_every_drive_to_switch_on_disabled_and_is_idempotent(make):
    backend = make(six('CSV'))
    backend.enable()
    backend.write(ActuatorCommand(backend.names, velocity=np.full(6, 0.2)))
    time.sleep(0.05)
    emulated = backend.emulator.drives
    backend.close()
    assert all(e.state == SOD for e in emulated)
    assert all(e.nmt_state == 0x7F for e in emulated)      # NMT pre-operational
    assert all(e.get(0x1016, 1) == 0 for e in emulated)    # no longer watching the master
    assert backend.network is None
    sync_count = backend.emulator.sync_count
    backend.close()
    time.sleep(0.05)
    assert backend.emulator.sync_count == sync_count       # SYNC off


# -- drive-side limits written at boot, honoured by the emulated drives ------------------------

def test_boot_writes_the_drive_side_limits_and_reads_them_back(make):
    backend = make(six('CSP'))
    d = backend.drives[0]
    cfg = backend.configuration[d.name]
    speed = int(round(d.max_motor_speed_rpm / d.velocity_unit_rpm))
    assert cfg[(0x607F, 0)] == speed and cfg[(0x6080, 0)] == speed
    assert (cfg[(0x607D, 1)], cfg[(0x607D, 2)]) == d.software_limits_increments()
    assert cfg[(0x6065, 0)] == d.following_error_increments()
    assert cfg[(0x3001, 2)] == d.current_limit_ma
    e = backend.emulator.drives[0]
    assert e.position_limits() == pytest.approx((d.position_min, d.position_max), abs=1e-5)
    assert e.speed_limit() == pytest.approx(6000 / 160 * 2 * np.pi / 60, rel=1e-6)


def test_csp_target_beyond_the_software_limit_is_clipped_there(make):
    start = [2.95] * 6
    backend = make(six('CSP'), emulator_options={'initial_positions': start})
    backend.enable()
    upper = backend.drives[0].position_max                     # 3.0171 rad
    for k in range(1, 60):                                     # 0.4 rad/s ramp to 3.19 rad
        backend.write(ActuatorCommand(backend.names, position=np.array(start) + 0.004 * k))
        time.sleep(0.01)
    wait_for(lambda: np.allclose(backend.read().position, upper, atol=2e-4),
             what='every joint stopped at 0x607D:02')
    assert all(e.statusword & 0x0800 for e in backend.emulator.drives)   # internal limit
    assert backend.state == BridgeState.ENABLED                 # clipped, not a fault
    time.sleep(0.1)
    assert np.all(backend.read().position <= upper + 2e-4)


def test_csp_step_beyond_the_speed_limit_lags_into_a_following_error_fault(make):
    backend = make(six('CSP'))
    backend.enable()
    t0 = time.monotonic()
    backend.write(ActuatorCommand(backend.names, position=np.full(6, 1.0)))
    wait_for(lambda: backend.state == BridgeState.FAULT, what='following error fault')
    elapsed = time.monotonic() - t0
    for e in backend.emulator.drives:
        assert e.error_code == 0x8611 and 0x8611 in e.emcy_sent
        assert abs(e.position) <= e.speed_limit() * elapsed + 1e-3   # never faster than 0x607F
    assert 'Following error' in backend.fault_reason


def test_csv_velocity_beyond_0x607f_is_clipped(make):
    backend = make(six('CSV'))
    backend.enable()
    backend.write(ActuatorCommand(backend.names, velocity=np.full(6, 2.4)))
    wait_for(lambda: all(abs(e.velocity) > 1.0 for e in backend.emulator.drives),
             what='the axes moving')
    for e in backend.emulator.drives:                # under the limit: passed through
        assert e.speed_limit() > 2.4 and abs(e.velocity) == pytest.approx(2.4, rel=1e-3)
    fast = [dataclasses.replace(d, max_motor_speed_rpm=1500) for d in six('CSV')]
    slow = make(fast)
    slow.enable()
    slow.write(ActuatorCommand(slow.names, velocity=np.full(6, 2.4)))
    wait_for(lambda: all(abs(e.velocity) > 0.5 for e in slow.emulator.drives),
             what='the slow axes moving')
    for e in slow.emulator.drives:
        assert abs(e.velocity) == pytest.approx(e.speed_limit(), rel=1e-3)
        assert e.speed_limit() < 2.4


def test_cst_torque_beyond_the_current_limit_is_clipped(make):
    backend = make(six('CST'))
    backend.enable()
    d = backend.drives[0]
    peak = d.current_limit_effort()                              # 9 A * 0.05 N m/A * 160 = 72
    backend.write(ActuatorCommand(backend.names, effort=np.array([100.0, 0, 0, 0, 0, 0])))
    e = backend.emulator.drives[0]
    wait_for(lambda: e.torque_command() != 0.0, what='the torque applied')
    assert e.torque_command() == pytest.approx(peak, rel=1e-3)
    assert peak == pytest.approx(72.0)


def test_a_bus_that_cannot_be_opened_is_one_error_naming_interface_and_channel():
    """No such SocketCAN interface (or none in this kernel): a HardwareError the bridge prints
    as one line, not a traceback from python-can."""
    backend = CanBackend(six('CST'), interface='socketcan', channel='exo_no_such_can9')
    with pytest.raises(HardwareError, match=r"cannot open the CAN bus \(can.interface="
                                            r"'socketcan', can.channel='exo_no_such_can9'\)"):
        backend.open()
    backend.close()
