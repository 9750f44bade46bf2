"""The writer's lock on a bag's storage file, so that no tool rewrites a bag still being written.

`BagWriter` holds an exclusive `flock` on its storage file from open to close; `bag_repair`
(or any tool that rewrites a storage file) takes the same lock without waiting and refuses the
bag while a writer holds it. The kernel drops the lock with the writer's process, so a bag
whose recorder was killed is free to repair at once. Advisory: a writer that is not
`BagWriter` (rosbag2's own recorder) takes no such lock.
"""
from __future__ import annotations

import fcntl
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO, Iterator

from .errors import BagBeingWrittenError

__all__ = ['hold_write_lock', 'exclusive_access']

def _lock(path: Path) -> BinaryIO:
    """The open file holding an exclusive lock on `path`; BagBeingWrittenError if taken."""
    handle = open(path, 'rb')
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise BagBeingWrittenError(
            f'{path} is being written by a running recorder (it holds the file lock); stop '
            'the recorder, or wait for it to close the bag, then try again', path) from None
    except BaseException:
        handle.close()
        raise
    return handle


def hold_write_lock(path: Path | str) -> BinaryIO:
    """Lock `path` for a writer; closing the returned file releases the lock."""
    return _lock(Path(path))


@contextmanager
def exclusive_access(path: Path | str) -> Iterator[None]:
    """Hold the lock on `path` for the block (a repair), refusing a bag being written."""
    handle = _lock(Path(path))
    try:
        yield
    finally:
        handle.close()
