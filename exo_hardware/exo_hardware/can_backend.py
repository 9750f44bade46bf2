"""CAN backend: maxon EPOS4 drives over CANopen CiA 402 (python-can + canopen).

What it does, as maxon's EPOS4 Firmware Specification and Communication Guide advise:

- boot (`open`): NMT reset communication, wait for every boot-up, read and check the identity
  0x1018, configure by SDO (0x6060 mode; motor data 0x3001 and a read-back check of the rated
  torque 0x6076 the torque unit depends on; following-error window 0x6065; software limits
  0x607D; max speeds 0x607F/0x6080; quick-stop deceleration 0x6085; PPM profile 0x6081/83/84;
  0x60C2 interpolation period for the cyclic modes; PDO mapping with every unused RPDO and TPDO
  invalidated; heartbeat producer 0x1017 on each drive and 0x1016 consumer of the master),
  NMT start, then a cycle thread that produces SYNC at `cycle_hz`, the master heartbeat, and
  one synchronous RPDO per drive per cycle (controlword + set-point; CSP adds RPDO2 with the
  velocity offset 0x60B1, the feed-forward of a position command). With `velocity_limit`
  (the joints' URDF limits; the bridge passes them), a CSP set-point moves by at most
  `CSP_SLEW_FRACTION` of that velocity times the cycle period from one SYNC to the next, so a
  set-point that jumps (its writer stalled while the cycle thread kept the SYNCs going) brings
  the arm there below its velocity limit, not in one cycle;
- feedback: one or two synchronous TPDOs per drive (statusword, position, torque; velocity,
  error code, mode display);
- the CiA 402 state machine per drive (`cia402.Cia402Stepper`, one controlword per cycle,
  deadlines, errors naming the drive and the stuck state); PPM streaming with the new-set-point
  / set-point-acknowledge handshake and change-set-immediately;
- supervision every cycle: heartbeat consumer of every drive (own monotonic timestamps, since
  canopen has no heartbeat watchdog), TPDO staleness, statusword fault bit, EMCY decoded into
  diagnostics; any of them stops all axes (quick stop) and latches FAULT. Nothing re-enables by
  itself: `reset_fault()` then `enable()`;
- shutdown (`close`, idempotent): quick stop, disable voltage, SYNC off, NMT pre-operational,
  bus closed.

With `emulate=True` the backend starts an `emulator.EmulatedBus` with one emulated EPOS4 per
drive on the same (virtual) channel first.
"""
from __future__ import annotations

import logging
import math
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import can
import canopen
import numpy as np
from canopen.sdo import SdoAbortedError, SdoCommunicationError
from exo_msgs_py.conversions import Level, Status

from .backend import ActuatorCommand, ActuatorSample, Backend, BridgeState
from .cia402 import SW, CW, Cia402Stepper, State, decode_state
from .emulator import EmulatedBus
from .epos4 import Epos4Drive, OperationMode, describe_abort, describe_emcy, \
    epos4_object_dictionary
from .errors import BridgeStateError, CommandError, ConfigError, DriveFaultError, \
    DriveTimeoutError, HardwareError, SdoAbortError

__all__ = ['CanBackend', 'CycleStats']

_log = logging.getLogger(__name__)

#: RPDO1 layout per mode: (objects, struct format). 6040 first.
_RPDO_LAYOUT = {
    OperationMode.PPM: ((0x6040, 0x607A), '<Hi'),
    OperationMode.CSP: ((0x6040, 0x607A, 0x60B2), '<Hih'),
    OperationMode.CSV: ((0x6040, 0x60FF, 0x60B2), '<Hih'),
    OperationMode.CST: ((0x6040, 0x6071), '<Hh'),
}
#: RPDO2 per mode, where one RPDO cannot hold every set-point: CSP's velocity offset 0x60B1
#: (the velocity feed-forward of a position command; 6040 + 607A + 60B2 fill RPDO1's 64 bits).
_RPDO2_LAYOUT = {OperationMode.CSP: ((0x60B1,), '<i')}
_TPDO_LAYOUTS = (((0x6041, 0x6064, 0x6077), '<Hih'), ((0x606C, 0x603F, 0x6061), '<iHb'))
_BITS = {0x6040: 16, 0x6041: 16, 0x6060: 8, 0x6061: 8, 0x6064: 32, 0x606C: 32, 0x6071: 16,
         0x6077: 16, 0x607A: 32, 0x60FF: 32, 0x60B1: 32, 0x60B2: 16, 0x603F: 16}
_PRIMARY = {OperationMode.PPM: 'position', OperationMode.CSP: 'position',
            OperationMode.CSV: 'velocity', OperationMode.CST: 'effort'}


@dataclass
class CycleStats:
    """Timing of the cycle thread: start lateness of every cycle after the first [s]."""

    period_s: float
    started_s: float = 0.0
    cycles: int = 0
    lateness_s: List[float] = field(default_factory=list)
    record: bool = False


#: a CSP set-point that jumps is sent at this fraction of the joint's velocity limit: the
#: supervisor stops the arm at the limit itself, so a drive's overshoot must not reach it
CSP_SLEW_FRACTION = 0.9


class _Axis:
    """Master-side state of one drive."""

    def __init__(self, drive: Epos4Drive, node: canopen.RemoteNode, timeout_s: float) -> None:
        self.drive = drive
        self.node = node
        self.name = drive.name
        self.stepper = Cia402Stepper(drive.name, timeout_s)
        objects, fmt = _RPDO_LAYOUT[drive.mode]
        self.rpdo_objects = objects
        self.rpdo = struct.Struct(fmt)
        self.rpdo_cob = 0x200 + drive.node_id
        objects2, fmt2 = _RPDO2_LAYOUT.get(drive.mode, ((), None))
        self.rpdo2_objects = objects2
        self.rpdo2 = struct.Struct(fmt2) if fmt2 else None
        self.rpdo2_cob = 0x300 + drive.node_id
        self.set_point = 0          # 607A / 60FF / 6071 in drive units
        self.sent_point: Optional[int] = None   # CSP: the 607A last sent (rate-limited)
        self.max_step_inc = 0       # CSP: largest 607A change per SYNC cycle (0: no limit)
        self.slewed_cycles = 0      # CSP: cycles whose 607A was held back by max_step_inc
        self.torque_offset = 0      # 60B2
        self.velocity_offset = 0    # 60B1 (CSP)
        self.ppm_pending: Optional[int] = None
        self.ppm_new_bit = False
        self.statusword = 0
        self.position_inc = 0
        self.velocity_units = 0
        self.torque_permille = 0
        self.error_code = 0
        self.mode_display = 0
        self.tpdo_s: Optional[float] = None
        self.prev_tpdo: Optional[Tuple[float, int]] = None
        self.velocity_estimate = 0.0
        self.hb_s: Optional[float] = None
        self.nmt_state: Optional[int] = None
        self.bootup = threading.Event()
        self.lost = False
        self.fault_seen = False
        self.walk_error: Optional[DriveTimeoutError] = None
        self.last_emcy: Optional[int] = None

    @property
    def state(self) -> State:
        return decode_state(self.statusword) if self.tpdo_s is not None else State.UNKNOWN


class CanBackend(Backend):
    """EPOS4 drives on a CAN bus, in drive-table order.

    Parameters: `drives` the drive table (`epos4.load_drive_table`); `interface`, `channel`,
    `bitrate` for python-can (`virtual` here, `socketcan` + `can0` on a real bus, where the
    bit rate is set with `ip link`); `cycle_hz` SYNC rate (the cyclic modes need a whole number
    of ms, 1..100, for 0x60C2); `heartbeat_ms` producer period of drives and master (a drive
    is lost after `heartbeat_timeout_factor` periods; each drive watches the master with 3
    periods); `emulate` start in-process emulated drives on the channel; `tpdo_count` 1
    (statusword, position, torque; velocity differentiated) or 2 (adds velocity, error code,
    mode display); `emulator_options` keyword arguments for `EmulatedBus`.

    Threads: one cycle thread (supervision, CiA 402 steps, RPDOs, SYNC, master heartbeat) and
    canopen's receive thread; `write`/`read`/`poll` only touch shared state under a lock. The
    cycle thread's timing is in `stats` (lateness recorded while `stats.record` is True). On
    CPython the GIL hand-over interval (5 ms by default) dominates its wake-up latency: a
    process running it at 500 Hz may want `sys.setswitchinterval(0.001)` (the hardware_bridge
    node sets it in mode can).
    """

    def __init__(self, drives: Sequence[Epos4Drive], interface: str = 'virtual',
                 channel: str = 'exo_can', bitrate: int = 1_000_000, cycle_hz: float = 100.0,
                 heartbeat_ms: int = 100, emulate: bool = False, *, master_node_id: int = 0x7F,
                 tpdo_count: int = 2, state_timeout_s: float = 2.0, boot_timeout_s: float = 2.0,
                 heartbeat_timeout_factor: float = 2.5, verify_config: bool = True,
                 summary_period_s: float = 1.0,
                 emulator_options: Optional[Mapping[str, Any]] = None,
                 velocity_limit: Optional[Sequence[float]] = None) -> None:
        drives = list(drives)
        if not drives:
            raise ConfigError('drive table is empty')
        if velocity_limit is not None:
            velocity_limit = [float(v) for v in velocity_limit]
            if len(velocity_limit) != len(drives) or not all(v > 0.0 for v in velocity_limit):
                raise ConfigError(f'velocity_limit={velocity_limit} must be {len(drives)} values '
                                  '> 0 (inf: no limit), one per drive')
        if not 0 < cycle_hz <= 1000.0:
            raise ConfigError(f'{cycle_hz=} outside (0, 1000] Hz')
        period_ms = 1000.0 / cycle_hz
        if any(d.mode.cyclic for d in drives) and (
                abs(period_ms - round(period_ms)) > 1e-9 or not 1 <= round(period_ms) <= 100):
            raise ConfigError(f'{cycle_hz=}: cyclic modes need a whole SYNC period of 1..100 ms '
                              f'for 0x60C2 (got {period_ms:.3f} ms)')
        if not 1 <= heartbeat_ms <= 65535:
            raise ConfigError(f'{heartbeat_ms=} outside 1..65535')
        if tpdo_count not in (1, 2):
            raise ConfigError(f'{tpdo_count=} must be 1 or 2')
        if not 1 <= master_node_id <= 127 or master_node_id in {d.node_id for d in drives}:
            raise ConfigError(f'{master_node_id=} must be 1..127 and not a drive node-ID')
        self.drives = drives
        self.velocity_limit = velocity_limit
        self.names = tuple(d.name for d in drives)
        self.interfaces = frozenset(_PRIMARY[d.mode] for d in drives)
        self.cyclic_position = all(d.mode == OperationMode.CSP for d in drives)
        self.interface, self.channel, self.bitrate = interface, channel, bitrate
        self.cycle_hz = float(cycle_hz)
        self.period_s = 1.0 / cycle_hz
        self.heartbeat_ms = int(heartbeat_ms)
        self.heartbeat_timeout_s = heartbeat_timeout_factor * heartbeat_ms / 1000.0
        self.emulate = emulate
        self.master_node_id = master_node_id
        self.tpdo_count = tpdo_count
        self.state_timeout_s = state_timeout_s
        self.boot_timeout_s = boot_timeout_s
        self.verify_config = verify_config
        self.summary_period_s = summary_period_s
        self.emulator: Optional[EmulatedBus] = None
        self._emulator_options = dict(emulator_options or {})
        self.network: Optional[canopen.Network] = None
        self.axes: List[_Axis] = []
        #: what the backend wrote by SDO, per drive name: {(index, subindex): value}
        self.configuration: Dict[str, Dict[Tuple[int, int], int]] = {}
        self.stats = CycleStats(self.period_s)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._statuses: List[Status] = []
        self._fault: Optional[str] = None         # latched until reset_fault
        self._quick_stop = False                  # latched until enable / disable
        self._opened = False
        self._closed = False
        self._next_summary_s = 0.0
        self._hb_next_s = 0.0
        self._next_cycle_error_s = 0.0
        self._last_cycle_s: Optional[float] = None
        self._grace_until_s = 0.0

    # -- life cycle ----------------------------------------------------------------------
    def open(self) -> None:
        """Boot and configure every drive; ends DISABLED (or FAULT if a drive boots faulted)."""
        if self._opened:
            return
        if self._closed:
            raise BridgeStateError('backend was closed; build a new one')
        self._opened = True
        try:
            if self.emulate:
                self.emulator = EmulatedBus(self.drives, interface=self.interface,
                                            channel=self.channel, bitrate=self.bitrate,
                                            master_node_id=self.master_node_id,
                                            **self._emulator_options).start()
            self.network = canopen.Network()
            self.network.NOTIFIER_SHUTDOWN_TIMEOUT = 1.0
            self.network.NOTIFIER_CYCLE = 0.05   # recv timeout: bounds the join at disconnect
            kwargs: Dict[str, Any] = dict(interface=self.interface, channel=self.channel)
            if self.interface != 'socketcan':
                kwargs['bitrate'] = self.bitrate
            try:
                self.network.connect(**kwargs)
            except (OSError, can.CanError, ValueError) as err:
                raise HardwareError(f'cannot open the CAN bus (can.interface={self.interface!r}, '
                                    f'can.channel={self.channel!r}): {err}') from err
            for drive in self.drives:
                node = canopen.RemoteNode(drive.node_id, epos4_object_dictionary(drive.node_id))
                self.network.add_node(node)
                axis = _Axis(drive, node, self.state_timeout_s)
                if self.velocity_limit is not None and drive.mode == OperationMode.CSP and \
                        math.isfinite(self.velocity_limit[len(self.axes)]):
                    axis.max_step_inc = max(1, int(
                        CSP_SLEW_FRACTION * self.velocity_limit[len(self.axes)] * self.period_s
                        * abs(drive.increments_per_output_unit())))
                self.axes.append(axis)
                self.network.subscribe(0x700 + drive.node_id, self._heartbeat_handler(axis))
                node.emcy.add_callback(self._emcy_handler(axis))
            self._boot(self.axes)
            for axis in self.axes:
                self._configure(axis)
            self._start(self.axes)
            self._thread = threading.Thread(target=self._run, name='can-backend-cycle',
                                            daemon=True)
            self._thread.start()
            self._wait_first_feedback(self.axes)
            now = time.monotonic()
            with self._lock:
                for axis in self.axes:
                    if axis.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                        axis.fault_seen = True
                        axis.error_code = axis.error_code or self._sdo_read(axis, 0x603F)
                        self._latch_fault(f'{axis.name} is in FAULT after boot: '
                                          f'{describe_emcy(axis.error_code)}', axis)
                    else:
                        axis.stepper.set_target(State.SWITCH_ON_DISABLED, now)
            self._wait([a for a in self.axes if a.state not in (State.FAULT,
                                                                State.FAULT_REACTION_ACTIVE)],
                       'open', fault_aborts=False)
        except BaseException:
            self._teardown()
            raise

    def _boot(self, axes: Sequence[_Axis]) -> None:
        for axis in axes:
            axis.bootup.clear()
            axis.hb_s = None
            axis.tpdo_s = None
            axis.nmt_state = None
            axis.node.nmt.send_command(0x82)      # reset communication
        deadline = time.monotonic() + self.boot_timeout_s
        for axis in axes:
            if not axis.bootup.wait(max(0.0, deadline - time.monotonic())):
                raise DriveTimeoutError(
                    f'no boot-up message within {self.boot_timeout_s} s after NMT reset '
                    f'communication (node-ID {axis.drive.node_id})', drive=axis.name)
        for axis in axes:
            vendor = self._sdo_read(axis, 0x1018, 1)
            if vendor != axis.drive.vendor_id:
                raise HardwareError(f'identity 0x1018:01 vendor-ID 0x{vendor:08X}, expected '
                                    f'0x{axis.drive.vendor_id:08X} (node-ID {axis.drive.node_id})',
                                    drive=axis.name)
            if axis.drive.product_code is not None:
                product = self._sdo_read(axis, 0x1018, 2)
                if product != axis.drive.product_code:
                    raise HardwareError(f'identity 0x1018:02 product code 0x{product:08X}, '
                                        f'expected 0x{axis.drive.product_code:08X}',
                                        drive=axis.name)

    def _configure(self, axis: _Axis) -> None:
        d = axis.drive
        written = self.configuration.setdefault(d.name, {})
        w = self._writer(axis, written)
        self._writer(axis, {})(0x6040, 0, 0)            # disable voltage before configuring
        w(0x6060, 0, int(d.mode))
        if d.velocity_exponent:
            w(0x60A9, 0, d.si_velocity_object)
        w(0x3001, 1, d.nominal_current_ma)
        w(0x3001, 2, d.current_limit_ma)
        w(0x3001, 5, d.torque_constant_unm_per_a)
        rated = self._sdo_read(axis, 0x6076, 0)
        if rated != d.rated_torque_unm:
            raise HardwareError(f'object 0x6076:00 motor rated torque reads {rated} uNm, the drive '
                                f'table gives {d.rated_torque_unm} uNm: torque units would be '
                                f'wrong', drive=d.name)
        w(0x6065, 0, d.following_error_increments())
        limits = d.software_limits_increments()
        if limits is not None:
            w(0x607D, 1, limits[0])
            w(0x607D, 2, limits[1])
        speed = int(round(d.max_motor_speed_rpm / d.velocity_unit_rpm))
        w(0x6080, 0, speed)
        w(0x607F, 0, speed)
        w(0x6085, 0, d.to_acceleration_rpm_s(d.quick_stop_deceleration))
        if d.mode == OperationMode.PPM:
            w(0x6081, 0, min(speed, abs(d.to_velocity_units(d.profile_velocity))))
            w(0x6083, 0, d.to_acceleration_rpm_s(d.profile_acceleration))
            w(0x6084, 0, d.to_acceleration_rpm_s(d.profile_acceleration))
        if d.mode.cyclic:
            w(0x60C2, 1, int(round(1000.0 / self.cycle_hz)))
            w(0x60C2, 2, -3)
        self._configure_communication(axis, w)
        if self.verify_config:
            for (index, sub), value in written.items():
                if index in (0x1400, 0x1401, 0x1402, 0x1403, 0x1800, 0x1801, 0x1802, 0x1803) \
                        and sub == 1:
                    continue
                back = self._sdo_read(axis, index, sub)
                if back != value:
                    raise HardwareError(f'object 0x{index:04X}:{sub:02X} reads back {back}, '
                                        f'wrote {value}', drive=d.name)

    def _configure_communication(self, axis: _Axis, w) -> None:
        d = axis.drive
        nid = d.node_id
        rpdo_objects = axis.rpdo_objects
        tpdos = _TPDO_LAYOUTS[:self.tpdo_count]
        for n in range(4):                                     # RPDOs
            cob = 0x200 + 0x100 * n + nid
            w(0x1400 + n, 1, cob | 0x80000000)
            if n == 0:
                w(0x1600, 0, 0)
                for sub, index in enumerate(rpdo_objects, start=1):
                    w(0x1600, sub, (index << 16) | _BITS[index])
                w(0x1600, 0, len(rpdo_objects))
                w(0x1400, 2, 1)                                # synchronous
                w(0x1400, 1, cob)
            elif n == 1 and axis.rpdo2 is not None:
                w(0x1601, 0, 0)
                for sub, index in enumerate(axis.rpdo2_objects, start=1):
                    w(0x1601, sub, (index << 16) | _BITS[index])
                w(0x1601, 0, len(axis.rpdo2_objects))
                w(0x1401, 2, 1)
                w(0x1401, 1, cob)
        for n in range(4):                                     # TPDOs
            cob = 0x180 + 0x100 * n + nid
            w(0x1800 + n, 1, cob | 0xC0000000)
            if n < len(tpdos):
                objects = tpdos[n][0]
                w(0x1A00 + n, 0, 0)
                for sub, index in enumerate(objects, start=1):
                    w(0x1A00 + n, sub, (index << 16) | _BITS[index])
                w(0x1A00 + n, 0, len(objects))
                w(0x1800 + n, 2, 1)                            # every SYNC
                w(0x1800 + n, 1, cob | 0x40000000)
        w(0x1016, 1, (self.master_node_id << 16) | min(0xFFFF, 3 * self.heartbeat_ms))
        w(0x1017, 0, self.heartbeat_ms)
        for n, (objects, fmt) in enumerate(tpdos):
            self.network.subscribe(0x180 + 0x100 * n + nid,
                                   self._tpdo_handler(axis, n, struct.Struct(fmt)))

    def _start(self, axes: Sequence[_Axis]) -> None:
        wait_s = max(self.boot_timeout_s, 3 * self.heartbeat_ms / 1000.0)
        deadline = time.monotonic() + wait_s
        for axis in axes:
            axis.nmt_state = None
            axis.node.nmt.send_command(0x01)                   # start remote node
        for axis in axes:
            while axis.nmt_state != 0x05 and time.monotonic() < deadline:
                time.sleep(0.002)
            if axis.nmt_state != 0x05:
                seen = 'no heartbeat' if axis.nmt_state is None else \
                    f'heartbeat state 0x{axis.nmt_state:02X}'
                raise DriveTimeoutError(f'{seen} within {wait_s:.1f} s of NMT start (heartbeat '
                                        f'0x1017 = {self.heartbeat_ms} ms): not Operational',
                                        drive=axis.name)

    def _wait_first_feedback(self, axes: Sequence[_Axis]) -> None:
        deadline = time.monotonic() + max(0.5, 20 * self.period_s)
        for axis in axes:
            while axis.tpdo_s is None and time.monotonic() < deadline:
                time.sleep(0.002)
            if axis.tpdo_s is None:
                raise DriveTimeoutError('no TPDO answered SYNC after NMT start', drive=axis.name)

    # -- SDO helpers ---------------------------------------------------------------------
    def _sdo_var(self, axis: _Axis, index: int, sub: int):
        entry = axis.node.sdo[index]
        return entry if isinstance(axis.node.object_dictionary[index],
                                   canopen.objectdictionary.ODVariable) else entry[sub]

    def _sdo_error(self, axis: _Axis, index: int, sub: int, err: Exception, what: str):
        name = self._object_name(axis, index, sub)
        if isinstance(err, SdoAbortedError):
            return SdoAbortError(f'SDO {what} of {name} refused: {describe_abort(err.code)}',
                                 drive=axis.name, index=index, subindex=sub, abort_code=err.code)
        return DriveTimeoutError(f'no SDO answer to the {what} of {name} '
                                 f'(object 0x{index:04X}:{sub:02X}): {err}', drive=axis.name)

    @staticmethod
    def _object_name(axis: _Axis, index: int, sub: int) -> str:
        try:
            obj = axis.node.object_dictionary[index]
            if not isinstance(obj, canopen.objectdictionary.ODVariable):
                obj = obj[sub]
            return f'"{obj.qualname}"'
        except KeyError:
            return 'object'

    def _sdo_read(self, axis: _Axis, index: int, sub: int = 0) -> int:
        try:
            return self._sdo_var(axis, index, sub).raw
        except (SdoAbortedError, SdoCommunicationError) as err:
            raise self._sdo_error(axis, index, sub, err, 'read') from err

    def _writer(self, axis: _Axis, written: Dict[Tuple[int, int], int]):
        def write(index: int, sub: int, value: int) -> None:
            try:
                self._sdo_var(axis, index, sub).raw = value
            except (SdoAbortedError, SdoCommunicationError) as err:
                raise self._sdo_error(axis, index, sub, err, f'write ({value})') from err
            written[(index, sub)] = value
        return write

    # -- receive handlers (notifier thread) ----------------------------------------------
    @staticmethod
    def _frame_time(timestamp: float) -> float:
        """Monotonic time a frame reached the bus (its wall-clock stamp), not when we ran.

        A receive backlog in this process must not look like a silent drive: python-can stamps
        frames on arrival (SocketCAN: kernel; virtual: at send), so the lag is subtracted.
        """
        lag = time.time() - timestamp
        return time.monotonic() - (lag if 0.0 < lag < 1.0 else 0.0)

    def _heartbeat_handler(self, axis: _Axis):
        def on_heartbeat(can_id: int, data: bytes, timestamp: float) -> None:
            if not data:
                return
            state = data[0] & 0x7F
            axis.nmt_state = state
            if state == 0:
                axis.bootup.set()
            else:
                axis.hb_s = self._frame_time(timestamp)
        return on_heartbeat

    def _tpdo_handler(self, axis: _Axis, n: int, layout: struct.Struct):
        def on_tpdo(can_id: int, data: bytes, timestamp: float) -> None:
            if len(data) != layout.size:
                return
            now = self._frame_time(timestamp)
            if n == 0:
                sw, pos, torque = layout.unpack(bytes(data))
                if axis.prev_tpdo is not None and now > axis.prev_tpdo[0]:
                    axis.velocity_estimate = (pos - axis.prev_tpdo[1]) / (now - axis.prev_tpdo[0])
                axis.prev_tpdo = (now, pos)
                axis.statusword, axis.position_inc, axis.torque_permille = sw, pos, torque
                axis.tpdo_s = now
            else:
                axis.velocity_units, axis.error_code, axis.mode_display = layout.unpack(
                    bytes(data))
        return on_tpdo

    def _emcy_handler(self, axis: _Axis):
        def on_emcy(err) -> None:
            text = describe_emcy(err.code, err.register)
            axis.last_emcy = err.code
            if err.code >> 8 == 0:
                self._status(Level.OK, axis, f'EMCY error reset: {text}', emcy=f'0x{err.code:04X}')
                return
            self._status(Level.ERROR, axis, f'EMCY {text}', emcy=f'0x{err.code:04X}',
                         register=f'0x{err.register:02X}')
            with self._lock:
                axis.error_code = err.code
                self._latch_fault(f'{axis.name}: EMCY {text}', axis)
        return on_emcy

    # -- cycle thread --------------------------------------------------------------------
    def _run(self) -> None:
        period = self.period_s
        stats = self.stats
        stats.started_s = next_s = time.monotonic()
        network = self.network
        while not self._stop.is_set():
            now = time.monotonic()
            if stats.cycles:
                if stats.record:
                    stats.lateness_s.append(now - next_s)
            stats.cycles += 1
            try:
                frames = self._cycle(now)
                for cob, data in frames:
                    network.send_message(cob, data)
                network.send_message(0x80, b'')                       # SYNC
                if now >= self._hb_next_s:
                    self._hb_next_s = max(self._hb_next_s + self.heartbeat_ms / 1000.0, now)
                    network.send_message(0x700 + self.master_node_id, b'\x05')
            except Exception as err:  # noqa: BLE001 - report (once a second), keep cycling
                if now >= self._next_cycle_error_s:
                    self._next_cycle_error_s = now + 1.0
                    self._status(Level.ERROR, None, f'cycle failed: {err!r}')
                    _log.exception('CAN cycle failed')
            next_s += period
            delay = next_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                next_s = time.monotonic()                             # re-anchor after a stall

    def _cycle(self, now: float) -> List[Tuple[int, bytes]]:
        frames = []
        with self._lock:
            self._supervise(now)
            for axis in self.axes:
                try:
                    word = axis.stepper.step(axis.statusword, now)
                except DriveTimeoutError as err:
                    axis.walk_error = err
                    self._status(Level.ERROR, axis, str(err))
                    word = axis.stepper._last_word
                if axis.drive.mode == OperationMode.PPM and axis.stepper.state == \
                        State.OPERATION_ENABLED and axis.stepper.target == State.OPERATION_ENABLED:
                    word |= self._ppm_bits(axis)
                if axis.drive.mode == OperationMode.CST:
                    frames.append((axis.rpdo_cob, axis.rpdo.pack(word, axis.set_point)))
                elif axis.drive.mode == OperationMode.PPM:
                    frames.append((axis.rpdo_cob, axis.rpdo.pack(word, axis.set_point)))
                else:
                    frames.append((axis.rpdo_cob, axis.rpdo.pack(word, self._csp_point(axis),
                                                                 axis.torque_offset)))
                if axis.rpdo2 is not None:
                    frames.append((axis.rpdo2_cob, axis.rpdo2.pack(axis.velocity_offset)))
        return frames

    def _csp_point(self, axis: _Axis) -> int:
        """The 607A to send this cycle: a CSP drive moves to each set-point by the next SYNC,
        so a set-point that jumps (the writer stalled while this thread kept the SYNCs going,
        or a command far from where the arm is) would move the arm at whatever speed that
        takes. While operation is enabled the sent set-point therefore moves toward the
        commanded one by at most `max_step_inc` a cycle (the joint's velocity limit), starting
        from the measured position; the same set-point otherwise."""
        if axis.max_step_inc <= 0:
            return axis.set_point
        if not (axis.stepper.state == State.OPERATION_ENABLED
                and axis.stepper.target == State.OPERATION_ENABLED):
            axis.sent_point = None
            return axis.set_point
        sent = axis.position_inc if axis.sent_point is None else axis.sent_point
        step = axis.set_point - sent
        limit = axis.max_step_inc
        if step > limit:
            sent, axis.slewed_cycles = sent + limit, axis.slewed_cycles + 1
        elif step < -limit:
            sent, axis.slewed_cycles = sent - limit, axis.slewed_cycles + 1
        else:
            sent = axis.set_point
        axis.sent_point = sent
        return sent

    def _ppm_bits(self, axis: _Axis) -> int:
        ack = axis.statusword & SW.SETPOINT_ACK
        if axis.ppm_new_bit:
            if ack:
                axis.ppm_new_bit = False
        elif axis.ppm_pending is not None and not ack:
            axis.set_point = axis.ppm_pending
            axis.ppm_pending = None
            axis.ppm_new_bit = True
        bits = int(CW.CHANGE_IMMEDIATELY)
        return bits | (int(CW.NEW_SETPOINT) if axis.ppm_new_bit else 0)

    # -- supervision ---------------------------------------------------------------------
    def _supervise(self, now: float) -> None:
        """Heartbeat, TPDO, NMT and fault checks of every drive; runs in the cycle thread.

        After a stall of this process (the cycle ran more than 2 periods late) the receive
        thread first gets half a heartbeat period to deliver what queued up meanwhile, so a
        stall of our own is not taken for silent drives.
        """
        stale_s = max(20 * self.period_s, self.heartbeat_timeout_s)
        if self._last_cycle_s is not None and now - self._last_cycle_s > 2 * self.period_s:
            self._grace_until_s = now + 0.5 * self.heartbeat_ms / 1000.0
        self._last_cycle_s = now
        timing_checks = now >= self._grace_until_s
        for axis in self.axes:
            if axis.lost:
                continue
            if timing_checks and axis.hb_s is not None and \
                    now - axis.hb_s > self.heartbeat_timeout_s:
                axis.lost = True
                self._latch_fault(f'{axis.name}: heartbeat lost ({(now - axis.hb_s) * 1000:.0f} '
                                  f'ms since the last, timeout '
                                  f'{self.heartbeat_timeout_s * 1000:.0f} ms)', axis)
                continue
            if timing_checks and axis.tpdo_s is not None and now - axis.tpdo_s > stale_s:
                axis.lost = True
                self._latch_fault(f'{axis.name}: no TPDO for {(now - axis.tpdo_s) * 1000:.0f} '
                                  f'ms (limit {stale_s * 1000:.0f} ms)', axis)
                continue
            if axis.tpdo_s is not None and axis.nmt_state not in (None, 0x05):
                axis.lost = True
                self._latch_fault(f'{axis.name}: heartbeat reports NMT state '
                                  f'0x{axis.nmt_state:02X}, not Operational', axis)
                continue
            state = axis.state
            if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if not axis.fault_seen:
                    axis.fault_seen = True
                    self._latch_fault(f'{axis.name}: statusword 0x{axis.statusword:04X} shows '
                                      f'{state.name}', axis)
            else:
                axis.fault_seen = False

    def _latch_fault(self, reason: str, axis: Optional[_Axis]) -> None:
        """Stop every axis (quick stop where enabled) and latch FAULT; caller holds the lock."""
        with self._lock:
            first = self._fault is None
            if first:
                self._fault = reason
            self._status(Level.ERROR, axis, f'all axes quick stop: {reason}' if first else reason)
            self._stop_all(time.monotonic())

    def _stop_all(self, now: float) -> None:
        for axis in self.axes:
            self._hold_commands(axis)
            axis.ppm_pending, axis.ppm_new_bit = None, False
            if axis.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
                axis.stepper.set_target(State.QUICK_STOP_ACTIVE, now, timeout_s=math.inf)
            elif axis.stepper.target != State.QUICK_STOP_ACTIVE:
                axis.stepper.set_target(State.SWITCH_ON_DISABLED, now, timeout_s=math.inf)

    def _hold_commands(self, axis: _Axis) -> None:
        """Set-points that do not move: current position, zero velocity or torque."""
        mode = axis.drive.mode
        axis.set_point = axis.position_inc if mode in (OperationMode.PPM, OperationMode.CSP) \
            else 0
        axis.torque_offset = 0
        axis.velocity_offset = 0

    def _status(self, level: Level, axis: Optional[_Axis], message: str, **values: str) -> None:
        name = f'can/{axis.name}' if axis is not None else 'can/bus'
        hw = f'EPOS4 node {axis.drive.node_id}' if axis is not None else f'{self.interface}:' \
                                                                         f'{self.channel}'
        self._statuses.append(Status(name, level, message, hw, dict(values)))
        if len(self._statuses) > 1000:
            del self._statuses[:-1000]
        if level >= Level.ERROR:
            _log.error('%s: %s', name, message)

    # -- Backend interface ---------------------------------------------------------------
    @property
    def state(self) -> BridgeState:
        """FAULT (latched, or an axis faulted or lost), QUICK_STOP, ENABLED (all axes), DISABLED."""
        with self._lock:
            states = [a.state for a in self.axes]
            if self._fault is not None or any(a.lost for a in self.axes) or any(
                    s in (State.FAULT, State.FAULT_REACTION_ACTIVE) for s in states):
                return BridgeState.FAULT
            if self._quick_stop or any(s == State.QUICK_STOP_ACTIVE for s in states):
                return BridgeState.QUICK_STOP
            if states and all(s == State.OPERATION_ENABLED for s in states):
                return BridgeState.ENABLED
            return BridgeState.DISABLED

    @property
    def fault_reason(self) -> Optional[str]:
        """Why FAULT is latched, or None."""
        return self._fault

    def read_joints(self) -> Optional[ActuatorSample]:
        """Joint state, or None when the drives move cables (no joint encoders on the bus)."""
        return None if any(d.is_cable for d in self.drives) else self.read()

    def _require_open(self) -> None:
        if not self._opened or self._closed or self._thread is None:
            raise BridgeStateError('backend is not open')

    def enable(self) -> None:
        """DISABLED or QUICK_STOP -> ENABLED, holding the current positions."""
        self._require_open()
        if self.state == BridgeState.FAULT:
            raise BridgeStateError(f'cannot enable in FAULT ({self._fault}); reset_fault first')
        now = time.monotonic()
        with self._lock:
            self._quick_stop = False
            for axis in self.axes:
                self._hold_commands(axis)
                axis.ppm_pending, axis.ppm_new_bit = None, False
                axis.walk_error = None
                axis.stepper.set_target(State.OPERATION_ENABLED, now)
        try:
            self._wait(self.axes, 'enable')
        except HardwareError:
            with self._lock:
                for axis in self.axes:
                    if not axis.lost:
                        axis.stepper.set_target(State.SWITCH_ON_DISABLED, time.monotonic(),
                                                timeout_s=math.inf)
            raise

    def disable(self) -> None:
        """Any state -> power stage off (Switch on disabled); a latched fault stays."""
        self._require_open()
        now = time.monotonic()
        with self._lock:
            self._quick_stop = False
            targets = []
            for axis in self.axes:
                self._hold_commands(axis)
                if axis.lost or axis.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                    axis.stepper.set_target(State.SWITCH_ON_DISABLED, now, timeout_s=math.inf)
                    continue
                axis.walk_error = None
                axis.stepper.set_target(State.SWITCH_ON_DISABLED, now)
                targets.append(axis)
        self._wait(targets, 'disable', fault_aborts=False)

    def quick_stop(self) -> None:
        """Decelerate every enabled axis to standstill and hold (Quick stop active)."""
        self._require_open()
        with self._lock:
            self._quick_stop = True
            self._stop_all(time.monotonic())
            targets = [a for a in self.axes if a.stepper.target == State.QUICK_STOP_ACTIVE]
        self._wait(targets, 'quick_stop', fault_aborts=False, deadline_s=self.state_timeout_s)

    def reset_fault(self) -> None:
        """FAULT -> DISABLED once the causes are gone: re-boots lost drives, resets faults."""
        self._require_open()
        with self._lock:
            lost = [a for a in self.axes if a.lost or a.last_emcy in (0x8120, 0x8130)
                    or a.error_code in (0x8120, 0x8130)]
        for axis in lost:                          # heartbeat faults need NMT reset comm first
            self._reboot(axis)
        now = time.monotonic()
        with self._lock:
            targets = []
            for axis in self.axes:
                self._hold_commands(axis)
                axis.walk_error = None
                axis.stepper.set_target(State.SWITCH_ON_DISABLED, now, reset_fault=True)
                targets.append(axis)
            self._fault = None
            self._quick_stop = False
        try:
            self._wait(targets, 'reset_fault', fault_aborts=False)
        except HardwareError as err:
            with self._lock:
                self._fault = f'reset_fault failed: {err}'
            raise
        with self._lock:
            for axis in self.axes:
                axis.error_code = 0
                axis.last_emcy = None
        self._status(Level.OK, None, 'faults reset; all axes disabled')

    def _reboot(self, axis: _Axis) -> None:
        """NMT reset communication of one drive, reconfigure it, start it again."""
        with self._lock:
            axis.lost = False
            axis.hb_s = None
            axis.tpdo_s = None
            axis.statusword = 0
            for n in range(self.tpdo_count):
                self.network.unsubscribe(0x180 + 0x100 * n + axis.drive.node_id)
        try:
            self._boot([axis])
            self._configure(axis)
            self._start([axis])
            self._wait_first_feedback([axis])
        except HardwareError as err:
            with self._lock:
                axis.lost = True
                self._fault = f'{axis.name}: re-boot failed: {err}'
            raise

    def write(self, cmd: ActuatorCommand) -> None:
        """Convert a validated SI command into drive units; discarded unless ENABLED.

        Each drive takes the field its mode follows (PPM/CSP position, CSV velocity, CST
        effort). Feed-forward: CSP sends velocity as 0x60B1 and effort as 0x60B2, CSV effort as
        0x60B2; PPM has no offset objects in its RPDO and ignores them (its profile generator
        sets the speed). Raises CommandError (before anything is sent) if names differ, a field the drive's
        mode needs is missing, a cable tension is negative, or a value overflows the drive type.
        """
        if tuple(cmd.names) != self.names:
            raise CommandError('names', f'{tuple(cmd.names)} differ from the drive table '
                                        f'{self.names}')
        new = []
        for i, axis in enumerate(self.axes):
            d = axis.drive
            field_name = _PRIMARY[d.mode]
            values = getattr(cmd, field_name)
            if values is None:
                raise CommandError(field_name, f'{d.name} runs {d.mode.name} and needs '
                                               f'{field_name}')
            value = float(values[i])
            offset = velocity_offset = 0
            if d.mode == OperationMode.CST:
                if d.is_cable and value < 0.0:
                    raise CommandError(f'effort[{i}]', f'cable {d.name} tension {value} N < 0',
                                       '>= 0')
                point = d.to_permille(value)
            elif d.mode == OperationMode.CSV:
                point = d.to_velocity_units(value)
            else:
                point = d.to_increments(value)
            if d.mode in (OperationMode.CSP, OperationMode.CSV) and cmd.effort is not None:
                offset = d.to_permille(float(cmd.effort[i]))
            if d.mode == OperationMode.CSP and cmd.velocity is not None:
                velocity_offset = d.to_velocity_units(float(cmd.velocity[i]))
            new.append((point, offset, velocity_offset))
        with self._lock:
            if self.state != BridgeState.ENABLED:
                return
            for axis, (point, offset, velocity_offset) in zip(self.axes, new):
                if axis.drive.mode == OperationMode.PPM:
                    if point != axis.set_point or axis.ppm_new_bit:
                        axis.ppm_pending = point
                else:
                    axis.set_point, axis.torque_offset = point, offset
                    axis.velocity_offset = velocity_offset

    def read(self) -> ActuatorSample:
        """Latest TPDO feedback in SI at the output (rad, rad/s, N m; cables m, m/s, N)."""
        with self._lock:
            position = np.array([a.drive.from_increments(a.position_inc) for a in self.axes])
            if self.tpdo_count == 2:
                velocity = np.array([a.drive.from_velocity_units(a.velocity_units)
                                     for a in self.axes])
            else:
                velocity = np.array([a.velocity_estimate / a.drive.increments_per_output_unit()
                                     for a in self.axes])
            effort = np.array([a.drive.from_permille(a.torque_permille) for a in self.axes])
            stamps = [a.tpdo_s for a in self.axes if a.tpdo_s is not None]
        return ActuatorSample(self.names, position, velocity, effort,
                              min(stamps) if stamps else time.monotonic())

    def poll(self, now_s: float) -> list:
        """New diagnostics: events as they happened, drive summaries every summary_period_s.

        The supervision itself runs every cycle in the cycle thread; poll also reports a
        stalled or dead cycle thread.
        """
        if not self._opened or self._closed:
            return []
        with self._lock:
            last = self._last_cycle_s
            if self._thread is not None and not self._thread.is_alive():
                self._latch_fault('the CAN cycle thread died: no SYNC, no heartbeat', None)
            elif last is not None and time.monotonic() - last > max(0.5, 50 * self.period_s):
                self._status(Level.WARN, None, f'CAN cycle stalled for '
                                               f'{time.monotonic() - last:.2f} s')
            statuses, self._statuses = self._statuses, []
            if now_s >= self._next_summary_s:
                self._next_summary_s = now_s + self.summary_period_s
                statuses.extend(self._summaries())
        return statuses

    def _summaries(self) -> List[Status]:
        out = []
        for axis in self.axes:
            state = axis.state
            if axis.lost or state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                level = Level.ERROR
            elif axis.statusword & (SW.WARNING | SW.INTERNAL_LIMIT):
                level = Level.WARN
            else:
                level = Level.OK
            text = 'lost' if axis.lost else state.name
            out.append(Status(f'can/{axis.name}', level, text, f'EPOS4 node {axis.drive.node_id}',
                              {'statusword': f'0x{axis.statusword:04X}',
                               'mode': axis.drive.mode.name,
                               'error_code': f'0x{axis.error_code:04X}',
                               'position_increments': str(axis.position_inc),
                               'setpoint_rate_limited_cycles': str(axis.slewed_cycles)}))
        return out

    def _wait(self, axes: Sequence[_Axis], what: str, fault_aborts: bool = True,
              deadline_s: Optional[float] = None) -> None:
        """Block the caller until every axis reached its target; raise the first walk error."""
        deadline = time.monotonic() + (deadline_s or self.state_timeout_s + 10 * self.period_s)
        while True:
            with self._lock:
                errors = [a.walk_error for a in axes if a.walk_error is not None]
                if errors:
                    raise errors[0]
                if fault_aborts and self._fault is not None:
                    raise DriveFaultError(f'{what} aborted: {self._fault}')
                pending = [a for a in axes if not (a.stepper.reached and a.tpdo_s is not None)]
            if not pending:
                return
            if time.monotonic() > deadline:
                axis = pending[0]
                raise DriveTimeoutError(f'{what}: did not reach {axis.stepper.target.name}',
                                        drive=axis.name, state=axis.state.name)
            time.sleep(0.002)

    def close(self) -> None:
        """Quick stop, disable, SYNC off, NMT pre-operational, bus closed; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None and self._thread.is_alive():
            try:
                now = time.monotonic()
                with self._lock:
                    for axis in self.axes:
                        if axis.state == State.OPERATION_ENABLED:
                            axis.stepper.set_target(State.QUICK_STOP_ACTIVE, now,
                                                    timeout_s=math.inf)
                self._wait_quietly([a for a in self.axes
                                    if a.stepper.target == State.QUICK_STOP_ACTIVE], 1.0)
                with self._lock:
                    for axis in self.axes:
                        self._hold_commands(axis)
                        axis.stepper.set_target(State.SWITCH_ON_DISABLED, time.monotonic(),
                                                timeout_s=math.inf)
                self._wait_quietly([a for a in self.axes if not a.lost and a.state not in (
                    State.FAULT, State.FAULT_REACTION_ACTIVE)], self.state_timeout_s)
                for axis in self.axes:   # the drives stop watching the master that goes away
                    if not axis.lost:
                        try:
                            self._sdo_var(axis, 0x1016, 1).raw = 0
                        except Exception:  # noqa: BLE001
                            pass
            except Exception:  # noqa: BLE001 - shutdown goes on
                _log.exception('close: stopping the drives failed')
        self._teardown()

    def _wait_quietly(self, axes: Sequence[_Axis], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if all(a.stepper.reached or a.lost or a.state in (
                        State.FAULT, State.FAULT_REACTION_ACTIVE) for a in axes):
                    return
            time.sleep(0.002)

    def _teardown(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.network is not None:
            try:
                if self.network.bus is not None:
                    self.network.send_message(0, bytes([0x80, 0]))   # all: pre-operational
            except Exception:  # noqa: BLE001
                pass
            if self.emulator is not None:     # let the emulated drives hear it before closing
                deadline = time.monotonic() + 0.5
                while time.monotonic() < deadline and any(
                        e.nmt_state == 0x05 and not e.faults.silent for e in self.emulator.drives):
                    time.sleep(0.002)
            try:
                self.network.disconnect()
            except Exception:  # noqa: BLE001
                pass
            self.network = None
        if self.emulator is not None:
            self.emulator.close()
        self._closed = True

    def __del__(self) -> None:
        try:
            if self._opened and not self._closed:
                self.close()
        except Exception:  # noqa: BLE001
            pass
