"""The small interface the hardware_bridge node drives: a sim loopback or real drives on CAN.

Every backend moves a fixed set of actuators, `names`: the robot's joints, or its cables for a
cable-driven robot. Arrays are in the order of `names` and SI at the joint (rad, rad/s, N m) or
at the cable (length m, m/s, tension N). Commands reach a backend already validated
(`exo_hardware.commands`): finite, in limits, one value per actuator.

Life cycle: ``open()`` (boot, configure; ends DISABLED) -> ``enable()`` -> ``write()`` /
``poll()`` / ``read()`` every cycle -> ``disable()`` -> ``close()``. Nothing moves unless the
state is ENABLED: ``write()`` in any other state is discarded. A fault moves the state to FAULT
(all axes stop); only an explicit ``reset_fault()`` (-> DISABLED) then ``enable()`` moves again.
"""
from __future__ import annotations

import abc
import enum
from dataclasses import dataclass
from typing import List, Optional

import numpy as np
from exo_msgs_py.conversions import Status

__all__ = ['BridgeState', 'ActuatorSample', 'ActuatorCommand', 'Backend', 'COMMAND_FIELDS']

COMMAND_FIELDS = ('position', 'velocity', 'effort')


class BridgeState(enum.Enum):
    """State of the whole set of actuators, as the bridge reports it.

    DISABLED: power stage off (brakes hold), CiA-402 Switch on disabled / Ready to switch on.
    ENABLED: every axis in Operation enabled, following commands.
    FAULT: at least one axis faulted or was lost; every axis stopped; needs reset_fault.
    QUICK_STOP: every axis decelerated to standstill and holds; needs enable to move again.
    """

    DISABLED = 'disabled'
    ENABLED = 'enabled'
    FAULT = 'fault'
    QUICK_STOP = 'quick_stop'


@dataclass(frozen=True)
class ActuatorSample:
    """Measured state of every actuator, in the order of `names`, at monotonic time `stamp_s`.

    Joints: position [rad], velocity [rad/s], effort [N m]. Cables: position = length [m],
    velocity [m/s], effort = tension [N].
    """

    names: tuple
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    stamp_s: float


@dataclass(frozen=True)
class ActuatorCommand:
    """A validated command in the order of `names`; the fields not None say the interface.

    position given: position servo (velocity, effort as feed-forward when also given);
    velocity only: velocity servo (effort as feed-forward); effort only: torque (tension) mode.
    """

    names: tuple
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    effort: Optional[np.ndarray] = None

    @property
    def interface(self) -> str:
        """'position', 'velocity' or 'effort': the servo loop this command selects."""
        if self.position is not None:
            return 'position'
        if self.velocity is not None:
            return 'velocity'
        return 'effort'


class Backend(abc.ABC):
    """Actuators behind the bridge. Subclasses set `names` (and may narrow `interfaces`).

    Supports ``with backend: ...`` (calls open() on entry, close() on exit).
    """

    names: tuple
    #: command fields this backend follows; a command using another field is rejected upstream
    #: (a CAN backend whose drives all run CST accepts {'effort'} only).
    interfaces: frozenset = frozenset(COMMAND_FIELDS)
    #: True when every actuator takes a position set-point at each cycle and holds it until
    #: the next (CSP): the bridge then leads position commands to the present (position_lead)
    cyclic_position: bool = False

    @abc.abstractmethod
    def open(self) -> None:
        """Boot and configure every actuator; ends DISABLED.

        Raises HardwareError naming the drive and the object that failed.
        """

    @abc.abstractmethod
    def enable(self) -> None:
        """DISABLED or QUICK_STOP -> ENABLED; holds the current position until the first command.

        Raises BridgeStateError from FAULT (reset_fault first), DriveTimeoutError if an axis
        does not get there in time.
        """

    @abc.abstractmethod
    def disable(self) -> None:
        """Any state -> DISABLED (power stage off, brakes on); a fault stays latched as FAULT."""

    @abc.abstractmethod
    def quick_stop(self) -> None:
        """ENABLED -> QUICK_STOP: decelerate every axis to standstill and hold there."""

    @abc.abstractmethod
    def reset_fault(self) -> None:
        """FAULT -> DISABLED once the cause is gone; never re-enables by itself."""

    @abc.abstractmethod
    def write(self, cmd: ActuatorCommand) -> None:
        """Send a validated command; discarded unless ENABLED."""

    @abc.abstractmethod
    def read(self) -> ActuatorSample:
        """Latest measured state of every actuator."""

    @abc.abstractmethod
    def poll(self, now_s: float) -> List[Status]:
        """Supervision step, called every bridge cycle with a monotonic time [s].

        Advances whatever needs time (SYNC, heartbeat deadlines, the sim's integration) and
        returns `exo_msgs_py.conversions.Status` entries for diagnostics (per drive, faults, EMCY).
        """

    @property
    @abc.abstractmethod
    def state(self) -> BridgeState:
        """Current BridgeState."""

    @abc.abstractmethod
    def close(self) -> None:
        """Safe shutdown, idempotent: quick stop, disable, stop cyclic traffic, release the bus."""

    # -- optional: joint-space state when the actuators are cables --------------------------
    @property
    def joint_names(self) -> tuple:
        """Joints whose state `read_joints()` reports; `names` for joint-driven backends."""
        return self.names

    def read_joints(self) -> Optional[ActuatorSample]:
        """Joint-space state (rad, rad/s, N m), or None when the backend cannot measure joints.

        Default: `read()` itself, for backends whose actuators are the joints.
        """
        return self.read() if self.joint_names == self.names else None

    def __enter__(self) -> 'Backend':
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
