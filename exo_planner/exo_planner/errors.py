"""Errors of exo_planner, all under `PlannerError` (an `ExoError`).

Errors from bad input (wrong length, NaN, unknown option, out of range, unreachable goal) also
derive from ValueError through `PlannerInputError`.
"""
from __future__ import annotations

from exo_msgs_py.errors import ExoError

__all__ = ['PlannerError', 'PlannerInputError', 'UnreachableGoalError', 'PlanFailedError']


class PlannerError(ExoError):
    """Base of every error exo_planner raises on purpose."""


class PlannerInputError(PlannerError, ValueError):
    """A goal, start, path or option is malformed or out of range; the message names the field."""


class UnreachableGoalError(PlannerInputError):
    """The goal is outside the robot's reachable workspace or joint limits."""


class PlanFailedError(PlannerError):
    """A plan was computed but cannot be followed within the limits (see its status)."""
