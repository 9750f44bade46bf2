"""maxon EPOS4 drive table entries, exact unit conversion, and the EPOS4 error code tables.

A drive moves one output: a joint (position rad, velocity rad/s, effort N m) or a cable
(length m, m/s, tension N). The chain from the drive's units to the output, with
theta_m the motor shaft angle and theta_o = theta_m / gear the gearbox output angle:

    increments  = theta_m * increments_per_rev / (2 pi)       (quadcounts = 4 x encoder pulses)
    y           = offset + k * theta_o,    k = direction (joint) or -direction * r (cable spool r)
    velocity    = d(theta_m)/dt * 60 / (2 pi) / 10**velocity_exponent   (rpm, 0x60A9 prefix)
    tau_m       = permille / 1000 * rated_torque                (rated = 0x6076 = I_nom * k_t)
    effort      = tau_m * gear * direction / s,     s = 1 (joint) or r (cable)

For a joint, effort * dy = tau_o * dtheta_o (power balance). For a cable, positive motor
torque along `direction` winds the spool in: the cable shortens and the tension (the pulling
force, which points against increasing length) is positive: tension = tau_o * direction / r.
Gear efficiency is not modelled (effort is the ideal reflected torque).
Sources: maxon's EPOS4 Firmware Specification (units, error codes) and EPOS4 Communication
Guide (SDO abort codes).
"""
from __future__ import annotations

import enum
import math
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import yaml

from .errors import CommandError, ConfigError

__all__ = [
    'OperationMode', 'Epos4Drive', 'load_drive_table', 'drive_table_path',
    'rpm_to_rad_s', 'rad_s_to_rpm', 'EMCY_CODES', 'SDO_ABORT_CODES', 'ERROR_REGISTER_BITS',
    'describe_emcy', 'describe_abort', 'MAXON_VENDOR_ID', 'INT32_RANGE', 'INT16_RANGE',
]

MAXON_VENDOR_ID = 0x000000FB
INT32_RANGE = (-(2 ** 31), 2 ** 31 - 1)
INT16_RANGE = (-(2 ** 15), 2 ** 15 - 1)
_TWO_PI = 2.0 * math.pi


class OperationMode(enum.IntEnum):
    """0x6060 values the EPOS4 supports [MLT EPOS_OPERATION_MODE_t]."""

    PPM = 1
    PVM = 3
    HMM = 6
    CSP = 8
    CSV = 9
    CST = 10

    @property
    def cyclic(self) -> bool:
        """CSP, CSV and CST follow a set-point per SYNC and need 0x60C2."""
        return self in (OperationMode.CSP, OperationMode.CSV, OperationMode.CST)


def rpm_to_rad_s(rpm: float) -> float:
    """Revolutions per minute to rad/s."""
    return rpm * _TWO_PI / 60.0


def rad_s_to_rpm(rad_s: float) -> float:
    """rad/s to revolutions per minute."""
    return rad_s * 60.0 / _TWO_PI


@dataclass(frozen=True)
class Epos4Drive:
    """One EPOS4 axis of the drive table; output units are rad (joint) or m (cable)."""

    name: str                          #: joint or cable name, as in the URDF / cable YAML
    node_id: int                       #: CANopen node-ID 1..127 (DIP switches / 0x2000)
    mode: OperationMode                #: 0x6060
    increments_per_rev: int            #: encoder increments per motor revolution (quadcounts)
    gear_ratio: float                  #: motor revolutions per output revolution (> 0)
    nominal_current_a: float           #: 0x3001:01 (written as mA)
    torque_constant_nm_per_a: float    #: 0x3001:05 (written as uNm/A)
    current_limit_a: float             #: 0x3001:02 output current limit (peak)
    direction: int = 1                 #: +1 or -1: sign between motor and output
    offset: float = 0.0                #: output position at 0 increments [rad or m]
    spool_radius_m: Optional[float] = None   #: cables only: spool radius at the gear output
    position_min: Optional[float] = None     #: software limit 0x607D:01 [rad or m]
    position_max: Optional[float] = None     #: software limit 0x607D:02 [rad or m]
    max_motor_speed_rpm: float = 10000.0     #: 0x6080 and 0x607F
    following_error_window: float = 0.05     #: 0x6065 [rad or m at the output]
    profile_velocity: float = 1.0            #: PPM 0x6081 [rad/s or m/s at the output]
    profile_acceleration: float = 5.0        #: PPM 0x6083/0x6084 [rad/s^2 or m/s^2]
    quick_stop_deceleration: float = 20.0    #: 0x6085 [rad/s^2 or m/s^2 at the output]
    velocity_exponent: int = 0               #: 0x60A9 prefix: velocity unit = 10**exp rpm (0..-6)
    vendor_id: int = MAXON_VENDOR_ID         #: expected 0x1018:01
    product_code: Optional[int] = None       #: expected 0x1018:02, None = not checked

    def __post_init__(self) -> None:
        def bad(key: str, problem: str) -> ConfigError:
            return ConfigError(f'drive {self.name!r}: {key}: {problem}')
        if not self.name:
            raise bad('name', 'empty')
        if not 1 <= int(self.node_id) <= 127:
            raise bad('node_id', f'{self.node_id} outside 1..127')
        object.__setattr__(self, 'mode', OperationMode(self.mode) if not isinstance(
            self.mode, str) else OperationMode[self.mode.upper()])
        if self.mode not in (OperationMode.PPM, OperationMode.CSP, OperationMode.CSV,
                             OperationMode.CST):
            raise bad('mode', f'{self.mode.name} not supported by the bridge (PPM, CSP, CSV, CST)')
        if int(self.increments_per_rev) <= 0:
            raise bad('increments_per_rev', f'{self.increments_per_rev} must be > 0')
        for key in ('gear_ratio', 'nominal_current_a', 'torque_constant_nm_per_a',
                    'current_limit_a', 'max_motor_speed_rpm', 'following_error_window',
                    'profile_velocity', 'profile_acceleration', 'quick_stop_deceleration'):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise bad(key, f'{value} must be finite and > 0')
        if self.direction not in (1, -1):
            raise bad('direction', f'{self.direction} must be +1 or -1')
        if self.spool_radius_m is not None and not (math.isfinite(self.spool_radius_m)
                                                    and self.spool_radius_m > 0.0):
            raise bad('spool_radius_m', f'{self.spool_radius_m} must be > 0')
        if not -6 <= self.velocity_exponent <= 0:
            raise bad('velocity_exponent', f'{self.velocity_exponent} outside -6..0')
        if (self.position_min is not None and self.position_max is not None
                and not self.position_min < self.position_max):
            raise bad('position_min', f'{self.position_min} must be < {self.position_max=}')
        if self.rated_torque_unm <= 0 or self.rated_torque_unm > 2 ** 32 - 1:
            raise bad('nominal_current_a', f'rated torque {self.rated_torque_unm} uNm out of U32')

    # -- derived -------------------------------------------------------------------------
    @property
    def is_cable(self) -> bool:
        """Whether the output is a cable (length, tension)."""
        return self.spool_radius_m is not None

    @property
    def output_gain(self) -> float:
        """k = dy/d(theta_o): direction for a joint, -direction * r for a cable."""
        return float(self.direction) * (-self.spool_radius_m if self.is_cable else 1.0)

    @property
    def rated_torque_unm(self) -> int:
        """0x6076 motor rated torque [uNm] = nominal current [mA] * k_t [uNm/A] / 1000."""
        return round(self.nominal_current_ma * self.torque_constant_unm_per_a / 1000)

    @property
    def rated_torque_nm(self) -> float:
        """Motor rated torque [N m] as the drive reports it (0x6076 quantised to uNm)."""
        return self.rated_torque_unm * 1e-6

    @property
    def nominal_current_ma(self) -> int:
        """0x3001:01 [mA]."""
        return round(self.nominal_current_a * 1000.0)

    @property
    def current_limit_ma(self) -> int:
        """0x3001:02 [mA]."""
        return round(self.current_limit_a * 1000.0)

    @property
    def torque_constant_unm_per_a(self) -> int:
        """0x3001:05 [uNm/A]."""
        return round(self.torque_constant_nm_per_a * 1e6)

    @property
    def velocity_unit_rpm(self) -> float:
        """One drive velocity unit in rpm (10**velocity_exponent)."""
        return 10.0 ** self.velocity_exponent

    @property
    def si_velocity_object(self) -> int:
        """0x60A9 value: prefix byte, 0xB4 (rev), 0x47 (min), 0 [EDS default 0x00B44700]."""
        return ((self.velocity_exponent & 0xFF) << 24) | 0x00B44700

    # -- position ------------------------------------------------------------------------
    def increments_per_output_unit(self) -> float:
        """d(increments)/dy: increments per rad (joint) or per m (cable)."""
        return self.gear_ratio * self.increments_per_rev / (_TWO_PI * self.output_gain)

    def to_increments(self, position: float) -> int:
        """Output position [rad or m] -> position increments (int32), rounded to nearest."""
        value = (position - self.offset) * self.increments_per_output_unit()
        return self._to_int(value, INT32_RANGE, 'position', position)

    def from_increments(self, increments: int) -> float:
        """Position increments -> output position [rad or m]."""
        return self.offset + increments / self.increments_per_output_unit()

    # -- velocity ------------------------------------------------------------------------
    def velocity_units_per_output_unit(self) -> float:
        """d(velocity units)/d(ydot): drive units per rad/s (joint) or per m/s (cable)."""
        return self.gear_ratio * rad_s_to_rpm(1.0) / (self.output_gain * self.velocity_unit_rpm)

    def to_velocity_units(self, velocity: float) -> int:
        """Output velocity [rad/s or m/s] -> drive velocity (motor rpm * 10**-exp), int32."""
        return self._to_int(velocity * self.velocity_units_per_output_unit(), INT32_RANGE,
                            'velocity', velocity)

    def from_velocity_units(self, units: int) -> float:
        """Drive velocity units -> output velocity [rad/s or m/s]."""
        return units / self.velocity_units_per_output_unit()

    def to_acceleration_rpm_s(self, acceleration: float) -> int:
        """Output acceleration magnitude [rad/s^2 or m/s^2] -> motor rpm/s (0x60AA fixed), >= 1."""
        value = abs(acceleration) * self.gear_ratio * rad_s_to_rpm(1.0) / abs(self.output_gain)
        return max(1, self._to_int(value, (0, 2 ** 32 - 1), 'acceleration', acceleration))

    # -- torque --------------------------------------------------------------------------
    @property
    def torque_arm(self) -> float:
        """tau_o / effort: direction (joint) or direction * r (cable tension)."""
        return float(self.direction) * (self.spool_radius_m if self.is_cable else 1.0)

    def permille_per_output_unit(self) -> float:
        """d(per-mille of 0x6076)/d(effort): per N m (joint) or per N (cable)."""
        return self.torque_arm / self.gear_ratio * 1000.0 / self.rated_torque_nm

    def to_permille(self, effort: float) -> int:
        """Output effort [N m or N] -> target torque in per-mille of rated torque (int16)."""
        return self._to_int(effort * self.permille_per_output_unit(), INT16_RANGE,
                            'effort', effort)

    def from_permille(self, permille: int) -> float:
        """Torque in per-mille of rated motor torque -> output effort [N m or N]."""
        return permille / self.permille_per_output_unit()

    def current_limit_effort(self) -> float:
        """Output effort the current limit allows [N m or N]: I_max * k_t * gear / s."""
        return self.current_limit_a * self.torque_constant_nm_per_a * self.gear_ratio / abs(
            self.torque_arm)

    # -- objects the backend writes ------------------------------------------------------
    def following_error_increments(self) -> int:
        """0x6065 following error window [increments]."""
        return self._to_int(self.following_error_window * abs(self.increments_per_output_unit()),
                            (0, 2 ** 32 - 1), 'following_error_window',
                            self.following_error_window)

    def software_limits_increments(self) -> Optional[tuple]:
        """(0x607D:01, 0x607D:02) in increments, ordered, or None if no limits are set."""
        if self.position_min is None or self.position_max is None:
            return None
        a, b = self.to_increments(self.position_min), self.to_increments(self.position_max)
        return (min(a, b), max(a, b))

    def _to_int(self, value: float, bounds: tuple, quantity: str, given: float) -> int:
        if not math.isfinite(value):
            raise CommandError(f'{self.name}.{quantity}', f'{given!r} is not finite')
        rounded = int(round(value))
        if not bounds[0] <= rounded <= bounds[1]:
            raise CommandError(f'{self.name}.{quantity}',
                               f'{given!r} is {rounded} drive units', f'{bounds}')
        return rounded

    @classmethod
    def from_mapping(cls, entry: Mapping[str, Any]) -> 'Epos4Drive':
        """Build from one YAML/dict entry; unknown keys raise ConfigError naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(entry) - known)
        if unknown:
            raise ConfigError(f'drive {entry.get("name", "?")!r}: unknown keys {unknown}; '
                              f'known: {sorted(known)}')
        required = {f.name for f in fields(cls)
                    if f.default is MISSING and f.default_factory is MISSING}
        missing = sorted(required - set(entry))
        if missing:
            raise ConfigError(f'drive {entry.get("name", "?")!r}: missing keys {missing}')
        try:
            return cls(**dict(entry))
        except (TypeError, KeyError) as err:
            raise ConfigError(f'drive {entry.get("name", "?")!r}: {err}') from err


def drive_table_path(robot: str) -> Path:
    """Path of the shipped drive table `epos4_<robot>.yaml` (source tree, then share/)."""
    name = f'epos4_{robot}.yaml'
    local = Path(__file__).resolve().parent.parent / 'config' / name
    if local.exists():
        return local
    try:
        from ament_index_python.packages import get_package_share_directory
        shared = Path(get_package_share_directory('exo_hardware')) / 'config' / name
        if shared.exists():
            return shared
    except Exception:  # noqa: BLE001 - ament index absent or package not found
        pass
    raise ConfigError(f'no drive table {name!r} for robot {robot!r} (looked in {local.parent})')


def load_drive_table(source: Union[str, Path, Sequence[Mapping[str, Any]]]) -> List[Epos4Drive]:
    """Drive table from a robot name, a YAML path, or a list of dicts; checks ids and names.

    YAML layout: ``drives: [ {name: ..., node_id: ..., mode: CST, ...}, ... ]`` (a bare list
    also works). Node-IDs and names must be unique.
    """
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.suffix:
            path = drive_table_path(str(source))
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(f'cannot read drive table {path}: {err}') from err
        entries = data.get('drives') if isinstance(data, dict) else data
    else:
        entries = source
    if not entries:
        raise ConfigError('drive table is empty')
    drives = [d if isinstance(d, Epos4Drive) else Epos4Drive.from_mapping(d) for d in entries]
    for attr in ('node_id', 'name'):
        values = [getattr(d, attr) for d in drives]
        dupes = sorted({str(v) for v in values if values.count(v) > 1})
        if dupes:
            raise ConfigError(f'drive table: duplicate {attr} {dupes}')
    return drives


# --- error tables ------------------------------------------------------------------------

#: EMCY / 0x603F error codes: code -> (name, reaction or recovery) [MLT ERROR_CODE_t; EPOSLIB].
EMCY_CODES: Dict[int, tuple] = {
    0x0000: ('No error / error reset', ''),
    0x1000: ('Generic error', 'reset fault'),
    0x2310: ('Overcurrent error', 'device disabled; reset fault'),
    0x2320: ('Power stage protection error', 'device disabled; reset fault'),
    0x3210: ('Overvoltage error', 'reset fault once the supply is in range'),
    0x3220: ('Undervoltage error', 'reset fault once the supply is in range'),
    0x4210: ('Thermal overload error (power stage)', 'let it cool, reset fault'),
    0x4380: ('Thermal motor overload error', 'let it cool, reset fault'),
    0x5113: ('Logic supply voltage too low', 'check the logic supply, reset fault'),
    0x5280: ('Hardware defect', 'reset device'),
    0x5281: ('Hardware incompatibility', 'reset device'),
    0x6320: ('Software parameter error', 'check the configuration, reset fault'),
    0x7320: ('Position sensor error', 'check the encoder, reset fault (clears homing)'),
    0x8110: ('CAN overrun error (object lost)', 'reaction per 0x6007; reset fault'),
    0x8111: ('CAN overrun error', 'reaction per 0x6007; reset fault'),
    0x8120: ('CAN passive mode error', 'NMT reset communication, then reset fault'),
    0x8130: ('CAN heartbeat error', 'NMT reset communication, then reset fault'),
    0x8150: ('CAN PDO COB-ID collision', 'fix the PDO COB-IDs, reset fault'),
    0x81FD: ('CAN bus off', 'check the bus, reset fault'),
    0x81FE: ('CAN Rx queue overflow', 'reset fault'),
    0x81FF: ('CAN Tx queue overflow', 'check inhibit times and the SYNC rate, reset fault'),
    0x8210: ('CAN PDO length error', 'fix the PDO mapping, reset fault'),
    0x8250: ('RPDO timeout', 'no PDO within the interpolation period 0x60C2; reset fault'),
    0x8611: ('Following error', '|demand - actual| > 0x6065; reset fault'),
    0x8A80: ('Negative limit switch error', 'reset fault'),
    0x8A81: ('Positive limit switch error', 'reset fault'),
    0x8A82: ('Software position limit error', 'reset fault'),
    0x8A88: ('STO error', 'restore the STO inputs, reset fault'),
    0xFF01: ('System overloaded', 'reset fault'),
    0xFF02: ('Watchdog error', 'reset fault'),
    0xFF0B: ('System peak overloaded', 'reset fault'),
}

#: 0x1001 error register bits [MLT ER_BITS_t].
ERROR_REGISTER_BITS = ('generic', 'current', 'voltage', 'temperature', 'communication',
                       'device profile', 'reserved', 'motion')

#: SDO abort codes [COMGUIDE Table 6-20; canopen sdo/exceptions.py].
SDO_ABORT_CODES: Dict[int, str] = {
    0x05040000: 'SDO protocol timed out',
    0x05040001: 'command specifier unknown',
    0x06010000: 'unsupported access to an object',
    0x06010001: 'attempt to read a write-only object',
    0x06010002: 'attempt to write a read-only object',
    0x06020000: 'object does not exist',
    0x06040041: 'object cannot be mapped to the PDO',
    0x06040042: 'PDO length exceeded',
    0x06040043: 'general parameter incompatibility',
    0x06040047: 'general internal incompatibility',
    0x06060000: 'access failed due to a hardware error',
    0x06070010: 'data type does not match, length does not match',
    0x06070012: 'data type does not match, length too high',
    0x06070013: 'data type does not match, length too low',
    0x06090011: 'sub-index does not exist',
    0x06090030: 'value range of parameter exceeded',
    0x06090031: 'value of parameter written too high',
    0x06090032: 'value of parameter written too low',
    0x060A0023: 'resource not available',
    0x08000000: 'general error',
    0x08000020: 'data cannot be transferred or stored',
    0x08000021: 'data cannot be transferred because of local control',
    0x08000022: 'data cannot be transferred in the present device state',
}


def describe_emcy(code: int, register: int = 0) -> str:
    """Readable text of an EMCY: 'Following error (0x8611): ...; register: motion'."""
    name, remedy = EMCY_CODES.get(code, (None, ''))
    if name is None:
        if 0x7300 <= code <= 0x73FF:
            name, remedy = 'Sensor error', 'check the sensors, reset fault'
        elif code >= 0xFF00:
            name = 'Device-specific error'
        else:
            name = 'Unknown error'
    bits = [b for i, b in enumerate(ERROR_REGISTER_BITS) if register & (1 << i)]
    text = f'{name} (0x{code:04X})'
    if remedy:
        text += f': {remedy}'
    if bits:
        text += f'; error register: {", ".join(bits)}'
    return text


def describe_abort(code: int) -> str:
    """Readable text of an SDO abort code."""
    if code in SDO_ABORT_CODES:
        return SDO_ABORT_CODES[code]
    if code >= 0x0F000000:
        return 'maxon-specific abort'
    return 'unknown abort code'


# --- object dictionary -------------------------------------------------------------------

#: The EPOS4 objects the bridge uses, after the EPOS4 Module 50/5 EDS (firmware 0x0170) [EDS]:
#: (index, subindex, name, data type, access, default). Subindex 0 of a record is its count.
#: A default of None means "served live" by the emulator (statusword, actual values).
_U8, _U16, _U32, _I8, _I16, _I32 = 0x5, 0x6, 0x7, 0x2, 0x3, 0x4
OD_ENTRIES: tuple = (
    (0x1000, 0, 'Device type', _U32, 'ro', 0x00020192),
    (0x1001, 0, 'Error register', _U8, 'ro', None),
    (0x1005, 0, 'COB-ID SYNC', _U32, 'rw', 0x00000080),
    (0x1014, 0, 'COB-ID EMCY', _U32, 'ro', None),
    (0x1016, 1, 'Consumer heartbeat time 1', _U32, 'rw', 0),
    (0x1016, 2, 'Consumer heartbeat time 2', _U32, 'rw', 0),
    (0x1017, 0, 'Producer heartbeat time', _U16, 'rw', 0),
    (0x1018, 1, 'Vendor-ID', _U32, 'ro', MAXON_VENDOR_ID),
    (0x1018, 2, 'Product code', _U32, 'ro', 0x63500000),      # made up: read your drive's
    (0x1018, 3, 'Revision number', _U32, 'ro', 0x01700000),   # made up as well
    (0x1018, 4, 'Serial number', _U32, 'ro', 0),
    (0x1029, 1, 'Error behavior communication error', _U8, 'rw', 0),
    (0x3001, 1, 'Nominal current', _U32, 'rw', 5000),
    (0x3001, 2, 'Output current limit', _U32, 'rw', 15000),
    (0x3001, 3, 'Number of pole pairs', _U8, 'rw', 1),
    (0x3001, 4, 'Thermal time constant winding', _U16, 'rw', 40),
    (0x3001, 5, 'Torque constant', _U32, 'rw', 0),
    (0x603F, 0, 'Error code', _U16, 'ro', None),
    (0x6007, 0, 'Abort connection option code', _I16, 'rw', 3),
    (0x6040, 0, 'Controlword', _U16, 'rw', 0),
    (0x6041, 0, 'Statusword', _U16, 'ro', None),
    (0x605A, 0, 'Quick stop option code', _I16, 'rw', 6),
    (0x6060, 0, 'Modes of operation', _I8, 'rw', 1),
    (0x6061, 0, 'Modes of operation display', _I8, 'ro', None),
    (0x6064, 0, 'Position actual value', _I32, 'ro', None),
    (0x6065, 0, 'Following error window', _U32, 'rw', 2000),
    (0x6067, 0, 'Position window', _U32, 'rw', 0xFFFFFFFF),
    (0x606C, 0, 'Velocity actual value', _I32, 'ro', None),
    (0x6071, 0, 'Target torque', _I16, 'rw', 0),
    (0x6076, 0, 'Motor rated torque', _U32, 'ro', None),
    (0x6077, 0, 'Torque actual value', _I16, 'ro', None),
    (0x607A, 0, 'Target position', _I32, 'rw', 0),
    (0x607D, 1, 'Min position limit', _I32, 'rw', -2147483648),
    (0x607D, 2, 'Max position limit', _I32, 'rw', 2147483647),
    (0x607F, 0, 'Max profile velocity', _U32, 'rw', 50000),
    (0x6080, 0, 'Max motor speed', _U32, 'rw', 50000),
    (0x6081, 0, 'Profile velocity', _U32, 'rw', 1000),
    (0x6083, 0, 'Profile acceleration', _U32, 'rw', 10000),
    (0x6084, 0, 'Profile deceleration', _U32, 'rw', 10000),
    (0x6085, 0, 'Quick stop deceleration', _U32, 'rw', 10000),
    (0x60A9, 0, 'SI unit velocity', _U32, 'rw', 0x00B44700),
    (0x60B0, 0, 'Position offset', _I32, 'rw', 0),
    (0x60B1, 0, 'Velocity offset', _I32, 'rw', 0),
    (0x60B2, 0, 'Torque offset', _I16, 'rw', 0),
    (0x60C2, 1, 'Interpolation time period value', _U8, 'rw', 0),
    (0x60C2, 2, 'Interpolation time index', _I8, 'rw', -3),
    (0x60F4, 0, 'Following error actual value', _I32, 'ro', None),
    (0x60FF, 0, 'Target velocity', _I32, 'rw', 0),
    (0x6502, 0, 'Supported drive modes', _U32, 'ro', 0x000003A5),
)
#: Objects that may be mapped into PDOs (EDS "PDOMapping=1" among OD_ENTRIES).
PDO_MAPPABLE = frozenset({0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6077,
                          0x607A, 0x60B0, 0x60B1, 0x60B2, 0x60F4, 0x60FF, 0x603F, 0x3001})


def epos4_object_dictionary(node_id: int) -> 'canopen.ObjectDictionary':
    """A canopen ObjectDictionary holding the EPOS4 subset the bridge uses (and PDO records).

    PDO defaults follow the EPOS4 EDS: RPDO1..4 on 0x200/0x300/0x400/0x500 + id, all valid
    (as the app note says a real drive ships them), mapping 6040 (+6060 / 607A / 60FF);
    TPDO1 valid on 0x180 + id mapping 6041, TPDO2..4 invalid; transmission type 255.
    """
    from canopen import objectdictionary as odm

    od = odm.ObjectDictionary()
    od.node_id = node_id
    groups: Dict[int, list] = {}
    for index, sub, name, dtype, access, default in OD_ENTRIES:
        groups.setdefault(index, []).append((sub, name, dtype, access, default))

    def variable(name, index, sub, dtype, access, default):
        var = odm.ODVariable(name, index, sub)
        var.data_type, var.access_type, var.default = dtype, access, default
        var.pdo_mappable = index in PDO_MAPPABLE
        return var

    def record(index, name, members):
        rec = odm.ODRecord(name, index)
        rec.add_member(variable('Highest sub-index supported', index, 0, _U8, 'ro',
                                max(m[0] for m in members)))
        for sub, mname, dtype, access, default in members:
            rec.add_member(variable(mname, index, sub, dtype, access, default))
        od.add_object(rec)

    for index, members in groups.items():
        if len(members) == 1 and members[0][0] == 0:
            sub, name, dtype, access, default = members[0]
            if index == 0x1014:
                default = 0x80 + node_id
            od.add_object(variable(name, index, 0, dtype, access, default))
        else:
            record(index, members[0][1].rsplit(' ', 1)[0], members)

    rpdo_maps = ((0x6040,), (0x6040, 0x6060), (0x6040, 0x607A), (0x6040, 0x60FF))
    sizes = {0x6040: 16, 0x6041: 16, 0x6060: 8, 0x6061: 8, 0x607A: 32, 0x60FF: 32,
             0x6064: 32, 0x606C: 32}
    tpdo_maps = ((0x6041,), (0x6041, 0x6061), (0x6041, 0x6064), (0x6041, 0x606C))
    for n in range(4):
        for base, maps, cob, valid in ((0x1400, rpdo_maps, 0x200, True),
                                       (0x1800, tpdo_maps, 0x180, n == 0)):
            cob_id = cob + 0x100 * n + node_id
            if base == 0x1800:
                cob_id |= 0x40000000 | (0 if valid else 0x80000000)
            comm = [(1, 'COB-ID', _U32, 'rw', cob_id), (2, 'Transmission type', _U8, 'rw', 255)]
            if base == 0x1800:
                comm.append((3, 'Inhibit time', _U16, 'rw', 10))
            record(base + n, f'{"RPDO" if base == 0x1400 else "TPDO"}{n + 1} parameter', comm)
            mapping = odm.ODRecord(f'{"RPDO" if base == 0x1400 else "TPDO"}{n + 1} mapping',
                                   base + 0x200 + n)
            entries = maps[n]
            mapping.add_member(variable('Number of mapped objects', base + 0x200 + n, 0, _U8,
                                        'rw', len(entries)))
            for sub in range(1, 9):
                value = (entries[sub - 1] << 16) | sizes[entries[sub - 1]] if sub <= len(
                    entries) else 0
                mapping.add_member(variable(f'Mapped object {sub}', base + 0x200 + n, sub, _U32,
                                            'rw', value))
            od.add_object(mapping)
    return od
