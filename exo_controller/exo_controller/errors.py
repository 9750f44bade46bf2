"""exo_controller's exception tree (shared by the control laws and the cable allocator)."""
from __future__ import annotations

from exo_msgs_py.errors import ExoError

__all__ = ['ControllerError', 'ControllerInputError']


class ControllerError(ExoError):
    """Base of every error exo_controller raises on purpose."""


class ControllerInputError(ControllerError, ValueError):
    """Bad input to a controller: wrong shape, non-finite, out of range, unknown name."""
