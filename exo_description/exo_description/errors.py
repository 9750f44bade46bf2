"""Errors of exo_description: all derive from `ModelError` (an `ExoError` and a `ValueError`)."""
from __future__ import annotations

from exo_msgs_py.errors import ExoError

__all__ = ['ModelError', 'UnreachableError', 'GeometryError']


class ModelError(ExoError, ValueError):
    """Bad input to a robot model: wrong length, non-finite value, unknown robot or frame."""


class GeometryError(ModelError):
    """A cable geometry (YAML file or dataclass) is malformed; the message names the field."""


class UnreachableError(ModelError):
    """Inverse kinematics found no configuration within the joint limits for the point."""
