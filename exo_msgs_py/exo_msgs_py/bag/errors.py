"""Errors of the bag tools; all derive from `exo_msgs_py.errors.ExoError`."""
from __future__ import annotations

from ..errors import ExoError

__all__ = ['BagError', 'BagNotFoundError', 'BagCorruptError', 'BagMetadataMissingError',
           'TopicNotFoundError', 'UnknownTypeError', 'BagExistsError', 'BagBeingWrittenError']


class BagError(ExoError):
    """Base of every error raised by `exo_msgs_py.bag`; `path` names the bag when known."""

    def __init__(self, message: str, path: object = None) -> None:
        self.path = path
        super().__init__(message)


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag folder or storage file does not exist."""


class BagExistsError(BagError, FileExistsError):
    """The output bag exists already; the tools never overwrite a bag."""


class BagBeingWrittenError(BagError):
    """A running writer (a recorder) still holds the bag's storage file (`lock`)."""


class BagCorruptError(BagError, ValueError):
    """The storage file is unreadable: bad magic, truncated records, broken database."""


class BagMetadataMissingError(BagCorruptError):
    """metadata.yaml is missing or unreadable (a recorder that was killed); run bag_repair."""


class TopicNotFoundError(BagError, KeyError):
    """A requested topic is not in the bag (or not on the graph)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ''


class UnknownTypeError(BagError, ValueError):
    """A message type is neither in the rosbags type store nor importable as a ROS message."""
