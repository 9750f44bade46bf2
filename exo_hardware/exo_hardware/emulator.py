"""In-process maxon EPOS4 emulator on a python-can bus, for tests, demos and benchmarks.

Each emulated drive is a `canopen.LocalNode` (its SDO server and object dictionary, see
`epos4.epos4_object_dictionary`) plus what LocalNode lacks (canopen's `node/local.py`,
`nmt.py`): NMT slave with boot-up after reset, heartbeat production (0x1017) and consumption of the
master (0x1016, EMCY 0x8130 and Pre-operational per 0x1029 on loss), PDO mapping read from
0x1400..0x1A03 when the node is started, RPDOs applied into the drive state (synchronous ones
at the next SYNC), TPDOs sent in answer to SYNC, the CiA 402 state machine, modes PPM (with the
new-set-point / set-point-acknowledge handshake), CSP, CSV and CST, an RPDO timeout (0x8250)
in the cyclic modes, and a motor + load model.

Motion model, per axis at every SYNC with dt the measured time since the previous SYNC
(output units: rad or m, N m or N):
- start: each axis at its `initial_position` (as if homed there; 0 by default);
- CSP: actual position follows target (+ offset 0x60B0) at each SYNC (an ideal position loop,
  so the velocity offset 0x60B1 is received and kept but has nothing to speed up), at most at
  the speed limit min(0x607F, 0x6080); a demand the axis cannot follow by more than the
  following-error window 0x6065 faults with 0x8611;
- CSV: velocity = target (+ offset), clipped to min(0x607F, 0x6080); position integrates it;
- CST: J * a = tau - b * v (built-in inertia J and viscous damping b), semi-implicit Euler in
  1 ms sub-steps; or, when a `dynamics` callback couples the drives to an arm model, the
  callback integrates the joint torques of all axes at once;
- PPM: trapezoidal profile (0x6081 within min(0x607F, 0x6080), 0x6083) to the accepted target;
- drive-side limits as written by the master: a position target beyond the software limits
  0x607D is clipped to the limit (PPM, CSP; CSV stops there), with statusword bit 11 (internal
  limit active) set; CST torque is clipped to the output current limit 0x3001:02 (per-mille
  of the rated torque = I_max / I_nom * 1000);
- Quick stop active: decelerate at 0x6085 to standstill, then hold;
- power stage off (Switch on disabled, Ready, Switched on, Fault): no torque.

Fault injection (`EmulatedDrive.faults` and helpers): EMCY with a chosen code (optionally with
the fault), following error, stop answering (heartbeat loss), drop or delay PDOs, refuse an SDO
with an abort code, boot in fault state.
"""
from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import canopen
import numpy as np
from canopen.sdo import SdoAbortedError

from .cia402 import CW, State
from .epos4 import Epos4Drive, OperationMode, epos4_object_dictionary
from .errors import ConfigError

__all__ = ['EmulatedDrive', 'EmulatedBus', 'DriveFaults', 'DynamicsCallback']

#: dynamics(dt_s, effort) -> (position, velocity): all axes in table order, output units.
DynamicsCallback = Callable[[float, np.ndarray], Tuple[np.ndarray, np.ndarray]]

_STATE_BITS = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0033,
    State.OPERATION_ENABLED: 0x0037,
    State.QUICK_STOP_ACTIVE: 0x0017,
    State.FAULT_REACTION_ACTIVE: 0x001F,
    State.FAULT: 0x0008,
}
_POWERED = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)
_FMT = {(8, True): 'b', (8, False): 'B', (16, True): 'h', (16, False): 'H',
        (32, True): 'i', (32, False): 'I'}
_SIGNED = (0x2, 0x3, 0x4)
NMT_BOOT, NMT_STOPPED, NMT_OPERATIONAL, NMT_PREOP = 0x00, 0x04, 0x05, 0x7F


@dataclass
class DriveFaults:
    """Fault injection knobs of one emulated drive (change them at any time)."""

    silent: bool = False                 #: answer nothing, send nothing (heartbeat loss)
    drop_tpdos: int = 0                  #: TPDOs still to drop (-1: all)
    drop_rpdos: int = 0                  #: received RPDOs still to ignore (-1: all)
    tpdo_delay_s: float = 0.0            #: send each TPDO this late
    #: (index, subindex or None for all) -> (abort code, 'read' | 'write' | 'both')
    sdo_refusals: Dict[Tuple[int, Optional[int]], Tuple[int, str]] = field(default_factory=dict)
    position_disturbance: float = 0.0    #: CSP/PPM: actual = demand - this [output units]
    rpdo_timeout: bool = True            #: raise 0x8250 when a cyclic mode misses an RPDO


@dataclass
class _Pdo:
    cob_id: int
    trans_type: int
    objects: List[Tuple[int, int]]       # (index, subindex)
    fmt: struct.Struct


class EmulatedDrive:
    """One EPOS4: a canopen LocalNode plus NMT, heartbeat, PDO, CiA 402 and a motor model.

    `inertia` [kg m^2 or kg] and `damping` [N m s/rad or N s/m] are at the output.
    `boot_fault_code`: boot into Fault with this error code (0x603F) and its EMCY.
    `initial_position` [rad or m at the output]: where the motor model starts, as if the axis
    had been homed there; the encoder 0x6064 reads it through the drive's offset and increments
    (NMT resets keep it: the shaft does not move when the drive reboots).
    """

    def __init__(self, drive: Epos4Drive, master_node_id: int = 0x7F, inertia: float = 0.05,
                 damping: float = 0.05, boot_fault_code: Optional[int] = None,
                 product_code: int = 0x63500000, initial_position: float = 0.0) -> None:
        self.drive = drive
        self.node_id = drive.node_id
        self.master_node_id = master_node_id
        self.inertia = inertia
        self.damping = damping
        self.boot_fault_code = boot_fault_code
        self.faults = DriveFaults()
        self.lock = threading.RLock()
        od = epos4_object_dictionary(drive.node_id)
        od[0x1018][2].default = product_code
        self.local = canopen.LocalNode(drive.node_id, od)
        self.local._write_callbacks.remove(self.local.nmt.on_write)  # our NMT owns 0x1017
        self.local.add_read_callback(self._on_sdo_read)
        self.local.add_write_callback(self._on_sdo_write)
        self.network: Optional[canopen.Network] = None
        # observable state
        self.nmt_state = NMT_BOOT
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.error_code = 0
        self.error_register = 0
        self.controlword = 0
        self.mode = OperationMode.PPM
        self.targets: Dict[int, int] = {0x607A: 0, 0x60FF: 0, 0x6071: 0, 0x60B0: 0,
                                        0x60B1: 0, 0x60B2: 0}
        self.received: List[Tuple[float, Dict[int, int]]] = []   # (time, RPDO values) log
        self.record_rpdos = False
        if not math.isfinite(initial_position):
            raise ConfigError(f'{drive.name}: initial_position={initial_position} is not finite')
        self.position = float(initial_position)      # output units
        self.velocity = 0.0
        self.effort = 0.0
        self.sync_count = 0
        self.tpdo_sent = 0
        self.emcy_sent: List[int] = []
        # internal
        self._rpdos: List[_Pdo] = []
        self._tpdos: List[_Pdo] = []
        self._pending: Dict[int, int] = {}
        self._rpdo_since_sync = True
        self._last_sync_s: Optional[float] = None
        self._last_tpdo_data: Dict[int, bytes] = {}
        self._hb_next_s = 0.0
        self._master_hb_s: Optional[float] = None
        self._ppm_target: Optional[float] = None
        self._ppm_queued: Optional[float] = None
        self._ppm_ack = False
        self._ppm_moving = False
        self._hold_position: Optional[float] = None
        self._csp_ref: Optional[float] = None
        self._lag = 0.0
        self._limit_active = False
        self._fra_since: Optional[float] = None
        self._timers: List[threading.Timer] = []
        self._needs_comm_reset = False
        self.coupled = False

    # -- wiring --------------------------------------------------------------------------
    def attach(self, network: canopen.Network) -> None:
        """Put the drive on `network` and power it on (boot-up, Pre-operational)."""
        self.network = network
        network.add_node(self.local)
        network.unsubscribe(0, self.local.nmt.on_command)
        network.unsubscribe(self.local.sdo.rx_cobid, self.local.sdo.on_request)
        network.subscribe(self.local.sdo.rx_cobid, self._on_sdo_request)
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x700 + self.master_node_id, self._on_master_heartbeat)
        self._power_on()

    def detach(self) -> None:
        """Stop timers and leave the network."""
        for timer in self._timers:
            timer.cancel()
        if self.network is not None:
            self.network.unsubscribe(0, self._on_nmt)
            self.network.unsubscribe(self.local.sdo.rx_cobid, self._on_sdo_request)
            self.network.subscribe(self.local.sdo.rx_cobid, self.local.sdo.on_request)
            self.network.subscribe(0, self.local.nmt.on_command)
            self.network.unsubscribe(0x700 + self.master_node_id, self._on_master_heartbeat)
            for pdo in self._rpdos:
                self.network.unsubscribe(pdo.cob_id, self._on_rpdo)
            self.local.remove_network()
            self.network = None

    # -- object access -------------------------------------------------------------------
    def get(self, index: int, subindex: int = 0) -> int:
        """Current value of an object (live objects computed, others from the store)."""
        live = self._live(index, subindex)
        if live is not None:
            return live
        obj = self.local._find_object(index, subindex)
        return obj.decode_raw(self.local.get_data(index, subindex))

    def _store(self, index: int, subindex: int, value: int) -> None:
        obj = self.local._find_object(index, subindex)
        self.local.data_store.setdefault(index, {})[subindex] = obj.encode_raw(value)

    def _live(self, index: int, subindex: int) -> Optional[int]:
        d = self.drive
        if index == 0x6041:
            return self.statusword
        if index == 0x6064:
            return int(round((self.position - d.offset) * d.increments_per_output_unit()))
        if index == 0x606C:
            return int(round(self.velocity * d.velocity_units_per_output_unit()))
        if index == 0x6077:
            return max(-32768, min(32767, int(round(self.effort * d.permille_per_output_unit()))))
        if index == 0x6061:
            return int(self.mode)
        if index == 0x6060:
            return int(self.mode)
        if index == 0x603F:
            return self.error_code
        if index == 0x1001:
            return self.error_register
        if index == 0x6040:
            return self.controlword
        if index == 0x6076:
            return round(self._u(0x3001, 1) * self._u(0x3001, 5) / 1000)
        if index == 0x60F4:
            return int(round(self.faults.position_disturbance * d.increments_per_output_unit()))
        if index in self.targets:
            return self.targets[index]
        return None

    def _u(self, index: int, subindex: int) -> int:
        obj = self.local._find_object(index, subindex)
        return obj.decode_raw(self.local.get_data(index, subindex))

    @property
    def statusword(self) -> int:
        """0x6041 from the CiA 402 state and the mode-specific bits."""
        word = _STATE_BITS[self.state]
        if self.nmt_state == NMT_OPERATIONAL:
            word |= 0x0200              # bit 9: remote (NMT Operational)
        if self.error_code and self.state not in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            word |= 0x0080              # warning
        if self.state == State.OPERATION_ENABLED:
            if self.mode == OperationMode.PPM:
                if self._ppm_ack:
                    word |= 0x1000
                if not self._ppm_moving:
                    word |= 0x0400
            else:
                word |= 0x1000          # drive follows the command value
            if self._limit_active:
                word |= 0x0800          # internal limit active (software position limit)
        if self.mode in (OperationMode.CSP, OperationMode.PPM) and \
                self._following_error_exceeded():
            word |= 0x2000              # following error
        return word

    # -- drive-side limits (as the master wrote them) ------------------------------------
    def speed_limit(self) -> float:
        """min(0x607F, 0x6080) at the output [rad/s or m/s]."""
        units = min(self._u(0x607F, 0), self._u(0x6080, 0))
        return abs(self.drive.from_velocity_units(units))

    def position_limits(self) -> Tuple[float, float]:
        """Software limits 0x607D at the output [rad or m], ordered (+-inf when unset)."""
        lo, hi = self._u(0x607D, 1), self._u(0x607D, 2)
        if lo <= -(1 << 31) and hi >= (1 << 31) - 1:
            return -math.inf, math.inf
        a, b = self.drive.from_increments(lo), self.drive.from_increments(hi)
        return min(a, b), max(a, b)

    def _clip_position(self, target: float) -> float:
        lo, hi = self.position_limits()
        clipped = min(max(target, lo), hi)
        self._limit_active = clipped != target
        return clipped

    # -- SDO callbacks -------------------------------------------------------------------
    def _refusal(self, index: int, subindex: int, access: str) -> Optional[int]:
        for key in ((index, subindex), (index, None)):
            hit = self.faults.sdo_refusals.get(key)
            if hit is not None and hit[1] in (access, 'both'):
                return hit[0]
        return None

    def _on_sdo_request(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not self.faults.silent:
            self.local.sdo.on_request(can_id, data, timestamp)

    def _on_sdo_read(self, index: int, subindex: int, od) -> Optional[int]:
        code = self._refusal(index, subindex, 'read')
        if code is not None:
            raise SdoAbortedError(code)
        with self.lock:
            return self._live(index, subindex)

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        code = self._refusal(index, subindex, 'write')
        if code is not None:
            raise SdoAbortedError(code)
        value = od.decode_raw(data)
        with self.lock:
            if (0x1400 <= index <= 0x1BFF) and self.nmt_state == NMT_OPERATIONAL:
                raise SdoAbortedError(0x08000022)   # PDO mapping only in Pre-operational
            if index in (0x3001, 0x60A9, 0x1600, 0x1601, 0x1602, 0x1603) and \
                    self.state in _POWERED:
                raise SdoAbortedError(0x08000022)
            if index == 0x6060 and value not in (1, 3, 6, 8, 9, 10):
                raise SdoAbortedError(0x06090030)
            if index == 0x60C2 and subindex == 1 and value > 100:
                raise SdoAbortedError(0x06090031)
            if index == 0x60C2 and subindex == 2 and value != -3:
                raise SdoAbortedError(0x06090030)
            if index in (0x1600, 0x1601, 0x1602, 0x1603, 0x1A00, 0x1A01, 0x1A02, 0x1A03) \
                    and subindex == 0:
                self._check_mapping(index, value)
            if index == 0x1017:
                self._hb_next_s = time.monotonic()
            self._apply(index, subindex, value)

    def _check_mapping(self, index: int, count: int) -> None:
        bits = 0
        for sub in range(1, count + 1):
            entry = self._u(index, sub)
            obj_index = entry >> 16
            if obj_index not in self.local.object_dictionary or not self.local._find_object(
                    obj_index, (entry >> 8) & 0xFF).pdo_mappable:
                raise SdoAbortedError(0x06040041)
            bits += entry & 0xFF
        if bits > 64:
            raise SdoAbortedError(0x06040042)

    # -- NMT and heartbeat ---------------------------------------------------------------
    def _power_on(self) -> None:
        with self.lock:
            self.local.data_store.clear()
            self.mode = OperationMode(self._u(0x6060, 0))
            self.controlword = 0
            self.error_code = 0
            self.error_register = 0
            self.state = State.SWITCH_ON_DISABLED
            if self.boot_fault_code is not None:
                self._enter_fault(self.boot_fault_code, send=False)
                self.state = State.FAULT
        self._reset_communication()
        if self.boot_fault_code is not None:
            self._send_emcy(self.boot_fault_code)

    def _reset_communication(self) -> None:
        with self.lock:
            for index in [i for i in self.local.data_store if 0x1000 <= i <= 0x1FFF]:
                del self.local.data_store[index]
            if self.network is not None:
                for pdo in self._rpdos:
                    self.network.unsubscribe(pdo.cob_id, self._on_rpdo)
            self._rpdos, self._tpdos = [], []
            self._master_hb_s = None
            self._pending.clear()
            self._needs_comm_reset = False
            self.nmt_state = NMT_BOOT
        self._send(0x700 + self.node_id, b'\x00')          # boot-up
        with self.lock:
            self.nmt_state = NMT_PREOP
            self._hb_next_s = time.monotonic()

    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.faults.silent or len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command == 0x81:
            self._power_on()
        elif command == 0x82:
            self._reset_communication()
        elif command == 0x01:
            with self.lock:
                self._read_pdo_config()
                self.nmt_state = NMT_OPERATIONAL
                self._rpdo_since_sync = True
        elif command in (0x02, 0x80):
            with self.lock:
                self._leave_operational()
                self.nmt_state = NMT_STOPPED if command == 0x02 else NMT_PREOP

    def _leave_operational(self) -> None:
        if self.nmt_state == NMT_OPERATIONAL and self.state == State.OPERATION_ENABLED:
            self._start_quick_stop()

    def _on_master_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not self.faults.silent:   # when it was sent (frame stamp), not when we got to it
            lag = time.time() - timestamp
            self._master_hb_s = time.monotonic() - (lag if 0.0 < lag < 1.0 else 0.0)

    def housekeeping(self, now_s: float, consume: bool = True) -> None:
        """Heartbeat production and consumption (if `consume`), fault reaction; every few ms."""
        if self.faults.silent:
            return
        send_hb = False
        with self.lock:
            period_ms = self._u(0x1017, 0)
            if period_ms and now_s >= self._hb_next_s:
                self._hb_next_s = max(self._hb_next_s + period_ms / 1000.0, now_s)
                send_hb = True
            consumer = self._u(0x1016, 1)
            consumer_ms = consumer & 0xFFFF
            if (consume and consumer_ms and (consumer >> 16) & 0x7F == self.master_node_id
                    and self._master_hb_s is not None
                    and now_s - self._master_hb_s > consumer_ms / 1000.0):
                self._master_hb_s = None
                lost = True
            else:
                lost = False
            if self.state == State.FAULT_REACTION_ACTIVE and self._fra_since is not None and (
                    self.nmt_state != NMT_OPERATIONAL or now_s - self._fra_since > 1.0):
                self.state = State.FAULT      # no SYNC to run the ramp on, or it took too long
                self.velocity = 0.0
        if send_hb:
            self._send(0x700 + self.node_id, bytes([self.nmt_state]))
        if lost:
            self.fault(0x8130)
            with self.lock:
                if self.nmt_state == NMT_OPERATIONAL and self._u(0x1029, 1) == 0:
                    self.nmt_state = NMT_PREOP

    # -- PDOs ----------------------------------------------------------------------------
    def _read_pdo_config(self) -> None:
        def read(base_comm: int, base_map: int) -> List[_Pdo]:
            pdos = []
            for n in range(4):
                cob = self._u(base_comm + n, 1)
                if cob & 0x80000000:
                    continue
                objects, fmt = [], '<'
                for sub in range(1, self._u(base_map + n, 0) + 1):
                    entry = self._u(base_map + n, sub)
                    index, subindex, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
                    obj = self.local._find_object(index, subindex)
                    objects.append((index, subindex))
                    fmt += _FMT[(bits, obj.data_type in _SIGNED)]
                pdos.append(_Pdo(cob & 0x7FF, self._u(base_comm + n, 2), objects,
                                 struct.Struct(fmt)))
            return pdos
        if self.network is not None:
            for pdo in self._rpdos:
                self.network.unsubscribe(pdo.cob_id, self._on_rpdo)
        self._rpdos = read(0x1400, 0x1600)
        self._tpdos = read(0x1800, 0x1A00)
        self._last_tpdo_data.clear()
        if self.network is not None:
            for pdo in self._rpdos:
                self.network.subscribe(pdo.cob_id, self._on_rpdo)

    def _on_rpdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        faults = self.faults
        if faults.silent or self.nmt_state != NMT_OPERATIONAL:
            return
        if faults.drop_rpdos:
            faults.drop_rpdos -= 1 if faults.drop_rpdos > 0 else 0
            return
        with self.lock:
            for pdo in self._rpdos:
                if pdo.cob_id == can_id:
                    break
            else:
                return
            if len(data) != pdo.fmt.size:
                self.fault(0x8210)
                return
            values = dict(zip((o[0] for o in pdo.objects), pdo.fmt.unpack(bytes(data))))
            self._rpdo_since_sync = True
            if self.record_rpdos:
                self.received.append((time.monotonic(), dict(values)))
            if pdo.trans_type <= 240:
                self._pending.update(values)
            else:
                self._apply_pdo(values)

    def on_sync(self, now_s: float) -> List[Tuple[float, int, bytes]]:
        """Apply latched RPDOs and step; return TPDO frames (delay_s, cob_id, data) to send."""
        if self.faults.silent or self.nmt_state != NMT_OPERATIONAL:
            return []
        with self.lock:
            dt = 0.0 if self._last_sync_s is None else min(max(now_s - self._last_sync_s, 0.0),
                                                           0.05)
            self._last_sync_s = now_s
            self.sync_count += 1
            if (not self._rpdo_since_sync and self.faults.rpdo_timeout and self.mode.cyclic
                    and self.state == State.OPERATION_ENABLED
                    and any(p.trans_type <= 240 for p in self._rpdos)):
                self.fault(0x8250)
            self._rpdo_since_sync = False
            pending, self._pending = self._pending, {}
            self._apply_pdo(pending)
            self._step_motion(dt)
            return self._tpdo_frames()

    def _tpdo_frames(self) -> List[Tuple[float, int, bytes]]:
        frames = []
        for pdo in self._tpdos:
            if not (1 <= pdo.trans_type <= 240 or pdo.trans_type >= 254):
                continue
            if 1 <= pdo.trans_type <= 240 and self.sync_count % pdo.trans_type:
                continue
            values = [self.get(i, s) for i, s in pdo.objects]
            data = pdo.fmt.pack(*values)
            if pdo.trans_type >= 254 and self._last_tpdo_data.get(pdo.cob_id) == data:
                continue
            self._last_tpdo_data[pdo.cob_id] = data
            if self.faults.drop_tpdos:
                self.faults.drop_tpdos -= 1 if self.faults.drop_tpdos > 0 else 0
                continue
            frames.append((self.faults.tpdo_delay_s, pdo.cob_id, data))
        return frames

    def _apply_pdo(self, values: Dict[int, int]) -> None:
        """Set-points first, the controlword last: its edges act on the new set-point."""
        for index, value in values.items():
            if index != 0x6040:
                self._apply(index, 0, value)
        if 0x6040 in values:
            self._apply(0x6040, 0, values[0x6040])

    # -- CiA 402 -------------------------------------------------------------------------
    def _apply(self, index: int, subindex: int, value: int) -> None:
        if index == 0x6040:
            self._on_controlword(value)
        elif index == 0x6060:
            mode = OperationMode(value)
            if mode != self.mode:
                self.mode = mode
                self._ppm_target = self._ppm_queued = None
                self._ppm_moving = False
        elif index in self.targets:
            self.targets[index] = value

    def _on_controlword(self, word: int) -> None:
        previous, self.controlword = self.controlword, word
        s = self.state
        rising_reset = word & 0x80 and not previous & 0x80
        if s == State.FAULT:
            if rising_reset and not self._needs_comm_reset:
                self.error_code = 0
                self.error_register = 0
                self.faults.position_disturbance = 0.0
                self.state = State.SWITCH_ON_DISABLED
                self._send_emcy(0x0000)
            return
        if s in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON):
            return
        if word & 0x82 == 0x00:                                   # disable voltage
            if s != State.SWITCH_ON_DISABLED:
                self.state = State.SWITCH_ON_DISABLED
        elif word & 0x86 == 0x02:                                 # quick stop
            if s == State.OPERATION_ENABLED:
                self._start_quick_stop()
            elif s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.SWITCH_ON_DISABLED
        elif word & 0x87 == 0x06:                                 # shutdown
            if s in (State.SWITCH_ON_DISABLED, State.SWITCHED_ON, State.OPERATION_ENABLED):
                self.state = State.READY_TO_SWITCH_ON
        elif word & 0x8F == 0x07:                                 # switch on / disable op
            if s in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
                self.state = State.SWITCHED_ON
        elif word & 0x8F == 0x0F:                                 # enable operation
            if s in (State.SWITCHED_ON, State.READY_TO_SWITCH_ON, State.QUICK_STOP_ACTIVE):
                self._enter_enabled()
        if self.state == State.OPERATION_ENABLED and self.mode == OperationMode.PPM:
            self._ppm_handshake(previous, word)

    def _enter_enabled(self) -> None:
        self.state = State.OPERATION_ENABLED
        self._hold_position = None
        self._csp_ref = None
        self._lag = 0.0
        self._limit_active = False
        self._ppm_target = self._ppm_queued = None
        self._ppm_moving = False
        self._ppm_ack = False

    def _start_quick_stop(self) -> None:
        self.state = State.QUICK_STOP_ACTIVE
        self._hold_position = None

    def _ppm_handshake(self, previous: int, word: int) -> None:
        if word & CW.NEW_SETPOINT and not previous & CW.NEW_SETPOINT:
            target = self.drive.from_increments(_i32(self.targets[0x607A]))
            if word & CW.RELATIVE:
                base = self._ppm_target if self._ppm_target is not None else self.position
                target = base + (target - self.drive.offset)
            target = self._clip_position(target)
            if word & CW.CHANGE_IMMEDIATELY or not self._ppm_moving:
                self._ppm_target, self._ppm_queued = target, None
                self._ppm_moving = True
                self._ppm_ack = True
            elif self._ppm_queued is None:
                self._ppm_queued = target
                self._ppm_ack = True
        elif not word & CW.NEW_SETPOINT and previous & CW.NEW_SETPOINT:
            self._ppm_ack = False

    def _following_error_exceeded(self) -> bool:
        window = self._u(0x6065, 0) / abs(self.drive.increments_per_output_unit())
        lag = self._lag if self.mode == OperationMode.CSP else self.faults.position_disturbance
        return abs(lag) > window

    def _enter_fault(self, code: int, send: bool = True) -> None:
        self.error_code = code
        group = {0x2: 0x02, 0x3: 0x04, 0x4: 0x08}.get(code >> 12, 0)      # current, voltage, temp
        if code >> 8 in (0x81, 0x82):
            group = 0x10                                                   # communication
        elif code >> 8 in (0x86, 0x8A):
            group = 0x80                                                   # motion
        self.error_register = 0x01 | group
        self.state = State.FAULT_REACTION_ACTIVE
        self._fra_since = time.monotonic()
        self._hold_position = None
        # heartbeat / CAN passive faults clear only after NMT reset communication [EPOSLIB]
        self._needs_comm_reset = code in (0x8120, 0x8130)

    def fault(self, code: int) -> None:
        """Enter Fault (through Fault reaction active) with `code` and send its EMCY."""
        with self.lock:
            if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                return
            self._enter_fault(code)
        self._send_emcy(code)

    def inject_emcy(self, code: int, fault: bool = True) -> None:
        """Send an EMCY with `code`; with `fault` the drive also enters Fault (as an EPOS4 does)."""
        if fault:
            self.fault(code)
        else:
            with self.lock:
                self.error_code = code
            self._send_emcy(code)

    def _send_emcy(self, code: int) -> None:
        if self.faults.silent or self.network is None:
            return
        self.emcy_sent.append(code)
        register = self.error_register if code else 0
        self._send(0x80 + self.node_id, struct.pack('<HB5s', code, register, b'\x00' * 5))

    def _send(self, can_id: int, data: bytes) -> None:
        if self.network is None or self.faults.silent:
            return
        try:
            self.network.send_message(can_id, data)
        except Exception:  # noqa: BLE001 - bus closing during shutdown
            pass

    # -- motion --------------------------------------------------------------------------
    def torque_command(self) -> float:
        """Output effort the drive applies now (CST or the hold torque), before the model."""
        d = self.drive
        if self.state != State.OPERATION_ENABLED:
            return 0.0
        if self.mode == OperationMode.CST:
            permille = _i16(self.targets[0x6071]) + _i16(self.targets[0x60B2])
            nominal = self._u(0x3001, 1)
            limit = self._u(0x3001, 2) / nominal * 1000.0 if nominal else 0.0
            return d.from_permille(max(-limit, min(limit, permille)))
        return 0.0

    def _step_motion(self, dt: float) -> None:
        d = self.drive
        s = self.state
        if s == State.OPERATION_ENABLED and self.mode == OperationMode.CSP:
            demand = d.from_increments(_i32(self.targets[0x607A]) + _i32(self.targets[0x60B0]))
            target = self._clip_position(demand)
            disturbance = self.faults.position_disturbance
            if self._csp_ref is None:
                self._csp_ref = self.position + disturbance
            max_step = self.speed_limit() * dt
            self._csp_ref += max(-max_step, min(max_step, target - self._csp_ref))
            new = self._csp_ref - disturbance
            self.velocity = (new - self.position) / dt if dt > 0 else 0.0
            self.position = new
            self._lag = target - new
            self.effort = d.from_permille(_i16(self.targets[0x60B2]))
            self._check_following_error()
        elif s == State.OPERATION_ENABLED and self.mode == OperationMode.CSV:
            v_max = self.speed_limit()
            demand = d.from_velocity_units(_i32(self.targets[0x60FF]) + _i32(self.targets[0x60B1]))
            self.velocity = max(-v_max, min(v_max, demand))
            new = self._clip_position(self.position + self.velocity * dt)
            if self._limit_active:
                self.velocity = 0.0
            self.position = new
            self.effort = d.from_permille(_i16(self.targets[0x60B2])) + self.damping * self.velocity
        elif s == State.OPERATION_ENABLED and self.mode == OperationMode.PPM:
            self._step_ppm(dt)
            self._check_following_error()
        elif s in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE):
            decel = self._u(0x6085, 0) / 60.0 * 2 * math.pi / d.gear_ratio * abs(d.output_gain)
            if self._hold_position is None:
                step = decel * dt
                self.velocity = 0.0 if abs(self.velocity) <= step else \
                    self.velocity - math.copysign(step, self.velocity)
                self.position += self.velocity * dt
                if self.velocity == 0.0:
                    self._hold_position = self.position
            else:
                self.position = self._hold_position
            if s == State.FAULT_REACTION_ACTIVE and self._hold_position is not None:
                self.state = State.FAULT      # fault reaction (0x605E: quick stop ramp) done
                self.velocity = 0.0
        elif s != State.OPERATION_ENABLED or self.mode != OperationMode.CST:
            self.effort = 0.0
            self._free_motion(0.0, dt)
        if s == State.OPERATION_ENABLED and self.mode == OperationMode.CST:
            self.effort = self.torque_command()
            if not self.coupled:   # a cable's tension pulls against increasing length
                self._free_motion(-self.effort if self.drive.is_cable else self.effort, dt)

    def _free_motion(self, effort: float, dt: float) -> None:
        if self.coupled or dt <= 0.0:
            return
        steps = max(1, int(math.ceil(dt / 0.001)))
        h = dt / steps
        for _ in range(steps):
            self.velocity += h * (effort - self.damping * self.velocity) / self.inertia
            self.position += h * self.velocity

    def _step_ppm(self, dt: float) -> None:
        d = self.drive
        if self._ppm_target is None or dt <= 0.0:
            self.velocity = 0.0
            return
        per_rpm = 2 * math.pi / 60.0 / d.gear_ratio * abs(d.output_gain)
        v_max = min(self._u(0x6081, 0) * d.velocity_unit_rpm * per_rpm, self.speed_limit())
        a_max = max(1, self._u(0x6083, 0)) * per_rpm
        error = self._ppm_target - self.position
        v_stop = math.sqrt(2.0 * a_max * abs(error))
        v_goal = math.copysign(min(v_max, v_stop), error)
        dv = max(-a_max * dt, min(a_max * dt, v_goal - self.velocity))
        self.velocity += dv
        step = self.velocity * dt
        if abs(step) >= abs(error) or abs(error) < 0.5 / abs(d.increments_per_output_unit()):
            self.position, self.velocity = self._ppm_target, 0.0
            if self._ppm_queued is not None:
                self._ppm_target, self._ppm_queued = self._ppm_queued, None
            else:
                self._ppm_moving = False
        else:
            self.position += step

    def _check_following_error(self) -> None:
        if self._following_error_exceeded():
            self.fault(0x8611)

    def set_coupled_state(self, position: float, velocity: float) -> None:
        """Position and velocity from an external dynamics model (output units)."""
        if self.state in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE) or (
                self.state == State.OPERATION_ENABLED and self.mode != OperationMode.CST):
            return
        self.position, self.velocity = float(position), float(velocity)


def _i32(value: int) -> int:
    return value - (1 << 32) if value >= 1 << 31 else value


def _i16(value: int) -> int:
    return value - (1 << 16) if value >= 1 << 15 else value


class EmulatedBus:
    """Emulated EPOS4s on a python-can channel, answering SYNC with their TPDOs.

    With `separate_networks=False` (default) all drives share one canopen Network (one bus
    object and one notifier thread: each frame is copied once for the emulator side); with
    True each drive gets its own Network on the channel, as separate devices would. A
    `dynamics` callback couples the CST axes to an arm model (needs one shared network).
    `initial_positions`: start position of each axis in table order [rad or m at the output]
    (None: 0), see `EmulatedDrive`.
    """

    def __init__(self, drives: Sequence[Epos4Drive], interface: str = 'virtual',
                 channel: str = 'exo_can', bitrate: int = 1_000_000, master_node_id: int = 0x7F,
                 dynamics: Optional[DynamicsCallback] = None, separate_networks: bool = False,
                 boot_fault: Optional[Dict[str, int]] = None, inertia: float = 0.05,
                 damping: float = 0.05, housekeeping_period_s: float = 0.005,
                 faults: Optional[Dict[str, DriveFaults]] = None,
                 initial_positions: Optional[Sequence[float]] = None) -> None:
        if dynamics is not None and separate_networks:
            raise ValueError('a dynamics callback needs separate_networks=False')
        drives = list(drives)
        if initial_positions is None:
            initial_positions = [0.0] * len(drives)
        initial_positions = [float(v) for v in initial_positions]
        if len(initial_positions) != len(drives):
            raise ConfigError(f'initial_positions has {len(initial_positions)} values but the '
                              f'drive table has {len(drives)} drives')
        boot_fault = dict(boot_fault or {})
        self.drives = [EmulatedDrive(d, master_node_id, inertia, damping, boot_fault.get(d.name),
                                     initial_position=q0)
                       for d, q0 in zip(drives, initial_positions)]
        self.by_name = {e.drive.name: e for e in self.drives}
        for name, knobs in (faults or {}).items():
            self.by_name[name].faults = knobs
        self.by_node = {e.node_id: e for e in self.drives}
        self.dynamics = dynamics
        self._groups: List[Tuple[canopen.Network, List[EmulatedDrive]]] = []
        self._bus_kwargs = dict(interface=interface, channel=channel, bitrate=bitrate)
        if interface == 'virtual':
            self._bus_kwargs['receive_own_messages'] = False
        self._period_s = housekeeping_period_s
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._separate = separate_networks
        self._closed = False
        self.sync_count = 0

    def start(self) -> 'EmulatedBus':
        """Connect, power every drive on, start the housekeeping thread."""
        groups = [[e] for e in self.drives] if self._separate else [list(self.drives)]
        for members in groups:
            network = canopen.Network()
            network.NOTIFIER_SHUTDOWN_TIMEOUT = 1.0
            network.NOTIFIER_CYCLE = 0.05   # recv timeout: bounds the join at disconnect
            network.connect(**self._bus_kwargs)
            network.subscribe(0x80, self._make_sync_handler(members))
            self._groups.append((network, members))
            for emulated in members:
                emulated.attach(network)
                emulated.coupled = self.dynamics is not None
        self._thread = threading.Thread(target=self._housekeeping, name='epos4-emulator',
                                        daemon=True)
        self._thread.start()
        return self

    def _make_sync_handler(self, members: List[EmulatedDrive]):
        def on_sync(can_id: int, data: bytes, timestamp: float) -> None:
            now = time.monotonic()
            self.sync_count += 1
            if self.dynamics is not None:
                self._step_dynamics(now)
            for emulated in members:
                for delay, cob_id, payload in emulated.on_sync(now):
                    if delay > 0.0:
                        timer = threading.Timer(delay, emulated._send, (cob_id, payload))
                        timer.daemon = True
                        emulated._timers = [t for t in emulated._timers if t.is_alive()]
                        emulated._timers.append(timer)
                        timer.start()
                    else:
                        emulated._send(cob_id, payload)
                    emulated.tpdo_sent += 1
        return on_sync

    def _step_dynamics(self, now: float) -> None:
        last = getattr(self, '_dyn_last', None)
        self._dyn_last = now
        dt = 0.0 if last is None else min(max(now - last, 0.0), 0.05)
        efforts = np.array([e.torque_command() for e in self.drives])
        position, velocity = self.dynamics(dt, efforts)
        for e, q, v in zip(self.drives, position, velocity):
            with e.lock:
                e.set_coupled_state(q, v)

    def _housekeeping(self) -> None:
        last = time.monotonic()
        grace_until = 0.0
        while not self._stop.wait(self._period_s):
            now = time.monotonic()
            if now - last > 4 * self._period_s:
                # this process stalled: let the receive thread deliver the queued heartbeats
                # before judging the master (a real drive does not stall with its master)
                grace_until = now + 0.05
            last = now
            for emulated in self.drives:
                try:
                    emulated.housekeeping(now, consume=now >= grace_until)
                except Exception:  # noqa: BLE001 - keep emulating the other drives
                    pass

    def __getitem__(self, name: str) -> EmulatedDrive:
        return self.by_name[name]

    def close(self) -> None:
        """Stop the thread, leave and disconnect the networks (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for network, members in self._groups:
            for emulated in members:
                emulated.detach()
            try:
                network.disconnect()
            except Exception:  # noqa: BLE001
                pass
        self._groups.clear()

    def __enter__(self) -> 'EmulatedBus':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
