"""The suite's exception tree: every package's errors derive from `ExoError`.

Errors that come from bad input also subclass `ValueError`, so callers that only know the
standard library still catch them.
"""
from __future__ import annotations

__all__ = ['ExoError', 'MessageError']


class ExoError(Exception):
    """Base of every error the exo suite raises on purpose."""


class MessageError(ExoError, ValueError):
    """A message (or its numpy counterpart) breaks the topic contract.

    `field` names the offending field (e.g. ``'position'`` or ``'name[2]'``) so a log line or a
    diagnostics entry can point at it.
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f'{field}: {problem}')
