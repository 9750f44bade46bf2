"""EPOS4 emulator against a plain canopen master on a virtual bus (no CanBackend involved)."""
import itertools
import struct
import threading
import time

import canopen
import numpy as np
import pytest
from canopen.sdo import SdoAbortedError

from exo_hardware.cia402 import State, decode_state
from exo_hardware.emulator import DriveFaults, EmulatedBus
from exo_hardware.epos4 import Epos4Drive, epos4_object_dictionary

_ids = itertools.count()
DRIVE = Epos4Drive(name='j1', node_id=5, mode='CST', increments_per_rev=4096, gear_ratio=100,
                   nominal_current_a=2.0, torque_constant_nm_per_a=0.05, current_limit_a=6.0)


def wait_for(cond, timeout_s=5.0, what='condition'):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.002)
    raise AssertionError(f'timed out waiting for {what}')


class Master:
    """A canopen master Network with one RemoteNode and a frame log."""

    def __init__(self, channel: str, node_id: int = 5) -> None:
        self.network = canopen.Network()
        self.network.NOTIFIER_SHUTDOWN_TIMEOUT = 0.5
        self.network.NOTIFIER_CYCLE = 0.05
        self.network.connect(interface='virtual', channel=channel)
        self.node = canopen.RemoteNode(node_id, epos4_object_dictionary(node_id))
        self.network.add_node(self.node)
        self.frames = []
        self.lock = threading.Lock()
        for cob in (0x700 + node_id, 0x80 + node_id, 0x180 + node_id):
            self.network.subscribe(cob, self._log)

    def _log(self, can_id, data, timestamp):
        with self.lock:
            self.frames.append((time.monotonic(), can_id, bytes(data)))

    def got(self, can_id):
        with self.lock:
            return [f for f in self.frames if f[1] == can_id]

    def close(self):
        self.network.disconnect()


@pytest.fixture
def rig():
    channel = f'emu_test_{next(_ids)}'
    bus = EmulatedBus([DRIVE], channel=channel, damping=0.0).start()
    master = Master(channel)
    yield bus, master, bus['j1']
    master.close()
    bus.close()


def test_sdo_identity_defaults_and_read_back(rig):
    bus, master, emu = rig
    sdo = master.node.sdo
    assert sdo[0x1018][1].raw == 0xFB
    assert sdo[0x6502].raw == 0x3A5
    assert sdo[0x1014].raw == 0x85
    sdo[0x6065].raw = 12345
    sdo[0x60C2][1].raw = 2
    assert sdo[0x6065].raw == 12345 and emu.get(0x6065) == 12345 and sdo[0x60C2][1].raw == 2
    sdo[0x3001][1].raw = 2000
    sdo[0x3001][5].raw = 50000
    assert sdo[0x6076].raw == 100000   # rated torque = 2000 mA * 50000 uNm/A / 1000


def test_sdo_refusal_injection_and_range_checks(rig):
    bus, master, emu = rig
    emu.faults.sdo_refusals[(0x6065, 0)] = (0x06090030, 'write')
    with pytest.raises(SdoAbortedError) as err:
        master.node.sdo[0x6065].raw = 1
    assert err.value.code == 0x06090030
    assert master.node.sdo[0x6065].raw == 2000          # reads still work
    with pytest.raises(SdoAbortedError) as err:
        master.node.sdo[0x60C2][1].raw = 101
    assert err.value.code == 0x06090031
    with pytest.raises(SdoAbortedError) as err:
        master.node.sdo[0x6060].raw = 4                   # profile torque: not on EPOS4
    assert err.value.code == 0x06090030


def test_reset_communication_boots_and_heartbeat_follows_0x1017(rig):
    bus, master, emu = rig
    master.node.nmt.send_command(0x82)
    wait_for(lambda: any(f[2] == b'\x00' for f in master.got(0x705)), what='boot-up')
    master.node.sdo[0x1017].raw = 50
    wait_for(lambda: len([f for f in master.got(0x705) if f[2] == b'\x7f']) >= 4, what='hb')
    beats = [f[0] for f in master.got(0x705) if f[2] == b'\x7f']
    assert np.median(np.diff(beats)) == pytest.approx(0.05, abs=0.02)
    master.node.nmt.send_command(0x01)
    wait_for(lambda: master.got(0x705)[-1][2] == b'\x05', what='operational heartbeat')


def test_state_machine_by_sdo_and_fault_reset_edge(rig):
    bus, master, emu = rig
    cw = master.node.sdo[0x6040]
    sw = lambda: decode_state(master.node.sdo[0x6041].raw)  # noqa: E731
    assert sw() == State.SWITCH_ON_DISABLED
    cw.raw = 0x06
    assert sw() == State.READY_TO_SWITCH_ON
    cw.raw = 0x0F                                          # EPOS4: 3 + 4 in one step
    assert sw() == State.OPERATION_ENABLED
    emu.inject_emcy(0x2310)
    wait_for(lambda: sw() == State.FAULT, what='fault')
    code, register = struct.unpack_from('<HB', master.got(0x85)[-1][2])
    assert code == 0x2310 and register & 0x01
    cw.raw = 0x80                                          # rising edge from 0x0F
    assert sw() == State.SWITCH_ON_DISABLED
    assert struct.unpack_from('<H', master.got(0x85)[-1][2])[0] == 0   # error reset EMCY


def configure_cst(master, node_id=5):
    sdo = master.node.sdo
    sdo[0x3001][1].raw = 2000
    sdo[0x3001][5].raw = 50000
    sdo[0x6060].raw = 10
    sdo[0x1400][1].raw = 0x80000200 + node_id
    sdo[0x1600][0].raw = 0
    sdo[0x1600][1].raw = 0x60400010
    sdo[0x1600][2].raw = 0x60710010
    sdo[0x1600][0].raw = 2
    sdo[0x1400][2].raw = 1
    sdo[0x1400][1].raw = 0x200 + node_id
    for n in (1, 2, 3):
        sdo[0x1400 + n][1].raw = 0x80000000 | (0x200 + 0x100 * n + node_id)
    sdo[0x1A00][0].raw = 0
    sdo[0x1A00][1].raw = 0x60410010
    sdo[0x1A00][2].raw = 0x60640020
    sdo[0x1A00][0].raw = 2
    sdo[0x1800][2].raw = 1
    master.node.nmt.send_command(0x01)


def run_sync(master, cw, torque, cycles, period=0.01, node_id=5):
    for _ in range(cycles):
        master.network.send_message(0x200 + node_id, struct.pack('<Hh', cw, torque))
        master.network.send_message(0x80, b'')
        time.sleep(period)


def test_sync_answered_with_mapped_tpdo_and_cst_moves_inertia_as_oracle(rig):
    bus, master, emu = rig
    configure_cst(master)
    run_sync(master, 0x06, 0, 3)
    run_sync(master, 0x0F, 0, 3)
    assert emu.state == State.OPERATION_ENABLED
    tpdos = master.got(0x185)
    assert tpdos and len(tpdos[-1][2]) == 6
    start_sync, start_pos = emu.sync_count, emu.position
    t0 = emu._last_sync_s
    run_sync(master, 0x0F, 400, 30)          # 400 permille of 0.1 N m at the motor, 100:1
    torque = 0.4 * 0.1 * 100                  # 4 N m at the joint
    elapsed = emu._last_sync_s - t0
    # oracle: from rest, J q'' = tau (no damping), torque active from the first SYNC after t0
    assert emu.effort == pytest.approx(torque)
    expected = 0.5 * torque / emu.inertia * elapsed ** 2
    assert emu.position - start_pos == pytest.approx(expected, rel=0.15)
    sw, pos = struct.unpack('<Hi', master.got(0x185)[-1][2])
    assert decode_state(sw) == State.OPERATION_ENABLED and sw & 0x1000
    assert abs(DRIVE.from_increments(pos) - emu.position) < 0.05
    assert emu.sync_count - start_sync == 30


def test_rpdo_timeout_and_dropped_tpdos(rig):
    bus, master, emu = rig
    configure_cst(master)
    run_sync(master, 0x06, 0, 2)
    run_sync(master, 0x0F, 0, 2)
    emu.faults.drop_tpdos = 3
    before = len(master.got(0x185))
    run_sync(master, 0x0F, 0, 5)
    assert len(master.got(0x185)) - before == 2
    master.network.send_message(0x80, b'')   # SYNC without an RPDO before it
    time.sleep(0.02)
    master.network.send_message(0x80, b'')
    wait_for(lambda: emu.error_code == 0x8250, what='RPDO timeout')
    assert emu.state in (State.FAULT, State.FAULT_REACTION_ACTIVE)


def test_delayed_tpdos_arrive_late(rig):
    bus, master, emu = rig
    configure_cst(master)
    run_sync(master, 0x06, 0, 2)
    emu.faults.tpdo_delay_s = 0.06
    before = len(master.got(0x185))
    sent = time.monotonic()
    master.network.send_message(0x205, struct.pack('<Hh', 0x06, 0))
    master.network.send_message(0x80, b'')
    wait_for(lambda: len(master.got(0x185)) > before, what='delayed TPDO')
    assert master.got(0x185)[before][0] - sent >= 0.05


def test_heartbeat_consumer_faults_drive_when_master_goes_silent(rig):
    bus, master, emu = rig
    configure_cst(master)
    master.node.sdo[0x1016][1].raw = (0x7F << 16) | 100
    run_sync(master, 0x06, 0, 2)
    run_sync(master, 0x0F, 0, 2)
    master.network.send_message(0x77F, b'\x05')           # one master heartbeat, then silence
    wait_for(lambda: emu.error_code == 0x8130, timeout_s=2.0, what='heartbeat error')
    assert 0x8130 in emu.emcy_sent and emu.nmt_state == 0x7F
    wait_for(lambda: emu.state == State.FAULT, what='fault after the reaction')
    emu._on_controlword(0x00)
    emu._on_controlword(0x80)
    assert emu.state == State.FAULT          # needs NMT reset communication first
    master.node.nmt.send_command(0x82)
    wait_for(lambda: emu.nmt_state == 0x7F)
    master.node.sdo[0x6040].raw = 0x00
    master.node.sdo[0x6040].raw = 0x80
    assert emu.state == State.SWITCH_ON_DISABLED


def test_silent_drive_answers_nothing(rig):
    bus, master, emu = rig
    master.node.sdo[0x1017].raw = 20
    wait_for(lambda: len(master.got(0x705)) >= 2, what='heartbeats')
    emu.faults.silent = True
    time.sleep(0.05)
    count = len(master.got(0x705))
    master.node.sdo.RESPONSE_TIMEOUT = 0.05
    with pytest.raises(canopen.SdoCommunicationError):
        master.node.sdo[0x1000].raw
    time.sleep(0.1)
    assert len(master.got(0x705)) == count


def test_boot_in_fault_state():
    channel = f'emu_test_{next(_ids)}'
    with EmulatedBus([DRIVE], channel=channel, boot_fault={'j1': 0x5113}) as bus:
        master = Master(channel)
        try:
            assert decode_state(master.node.sdo[0x6041].raw) == State.FAULT
            assert master.node.sdo[0x603F].raw == 0x5113
        finally:
            master.close()


def test_following_error_injection_in_csp():
    channel = f'emu_test_{next(_ids)}'
    drive = Epos4Drive(name='j1', node_id=5, mode='CSP', increments_per_rev=4096, gear_ratio=100,
                       nominal_current_a=2.0, torque_constant_nm_per_a=0.05, current_limit_a=6.0)
    with EmulatedBus([drive], channel=channel, faults={'j1': DriveFaults()}) as bus:
        master = Master(channel)
        try:
            emu = bus['j1']
            sdo = master.node.sdo
            sdo[0x6060].raw = 8
            sdo[0x1400][2].raw = 1
            sdo[0x1600][0].raw = 0
            sdo[0x1600][1].raw = 0x60400010
            sdo[0x1600][2].raw = 0x607A0020
            sdo[0x1600][0].raw = 2
            for n in (1, 2, 3):
                sdo[0x1400 + n][1].raw = 0x80000000
            master.node.nmt.send_command(0x01)
            for cw in (0x06, 0x0F, 0x0F):
                master.network.send_message(0x205, struct.pack('<Hi', cw, 1000))
                master.network.send_message(0x80, b'')
                time.sleep(0.01)
            assert emu.state == State.OPERATION_ENABLED
            assert emu.get(0x6064) == 1000                       # ideal CSP tracking
            emu.faults.position_disturbance = 0.1                 # rad: beyond 2000 increments
            master.network.send_message(0x205, struct.pack('<Hi', 0x0F, 1000))
            master.network.send_message(0x80, b'')
            wait_for(lambda: emu.error_code == 0x8611, what='following error')
        finally:
            master.close()
