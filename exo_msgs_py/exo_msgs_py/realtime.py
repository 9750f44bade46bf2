"""Real-time scheduling for a suite process: SCHED_FIFO on every thread (or on its DDS
threads only), memory locked.

`apply(priority)` sets SCHED_FIFO at `priority` for every thread the process has now (Linux
takes a thread id where `sched_setscheduler` wants a pid; threads created later inherit the
policy of their creator) and locks current and future memory (mlockall), so page faults do not
stall a cycle. It never raises for lack of permission: it returns a one-line description of
what it did, or a warning saying how to allow it. Call it after the node is built (the DDS
threads exist by then).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

__all__ = ['apply', 'apply_logged', 'DDS_THREADS', 'HOW_TO_ALLOW', 'MCL_CURRENT',
           'MCL_FUTURE']

MCL_CURRENT = 1
MCL_FUTURE = 2
HOW_TO_ALLOW = ('to allow it: run as root, or give the user rtprio and memlock in '
                '/etc/security/limits.conf (e.g. "@realtime - rtprio 98" and '
                '"@realtime - memlock unlimited", then log in again) or CAP_SYS_NICE + '
                'CAP_IPC_LOCK; a PREEMPT_RT kernel is recommended')


# Fast DDS's threads that take datagrams off the sockets and answer the reliability protocol
# (heartbeats, repairs): at FIFO they keep a busy process's sockets drained into its readers'
# histories, while the process's own (Python) work stays at normal priority
DDS_THREADS = ('dds.udp', 'dds.shm', 'dds.ev', 'dds.rx', 'dds.asyn')


def _thread_ids(prefixes: Optional[Sequence[str]] = None) -> List[int]:
    try:
        tasks = sorted(Path('/proc/self/task').iterdir(), key=lambda p: int(p.name))
    except OSError:
        return [0] if prefixes is None else []
    if prefixes is None:
        return [int(p.name) for p in tasks]
    out = []
    for task in tasks:
        try:
            name = (task / 'comm').read_text().strip()
        except OSError:
            continue
        if name.startswith(tuple(prefixes)):
            out.append(int(task.name))
    return out


def _set_fifo(priority: int, prefixes: Optional[Sequence[str]] = None
              ) -> Tuple[int, List[str]]:
    done, errors = 0, []
    param = os.sched_param(priority)
    for tid in _thread_ids(prefixes):
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            done += 1
        except ProcessLookupError:
            continue            # the thread ended meanwhile
        except OSError as err:
            errors.append(f'thread {tid}: {err.strerror or err}')
    return done, errors


def _lock_memory() -> str:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
    except OSError as err:
        return f'mlockall unavailable ({err})'
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        return f'mlockall failed ({os.strerror(ctypes.get_errno())})'
    return ''


def apply(priority: int, lock_memory: bool = True,
          threads: Optional[Sequence[str]] = None) -> str:
    """SCHED_FIFO at `priority` (1..99; 0 = off) for every thread, mlockall; what was done.

    `threads`: only the threads whose names start with one of these (e.g. `DDS_THREADS`).
    Returns 'realtime off' for 0, 'SCHED_FIFO 50 on 12 threads, memory locked' on success, or
    a text starting with 'WARNING' saying what failed and how to allow it. Raises ValueError
    only for a priority outside 0..99.
    """
    if isinstance(priority, bool) or not isinstance(priority, int):
        raise ValueError(f'realtime priority {priority!r} must be an integer in 0..99')
    if priority == 0:
        return 'realtime off'
    if not hasattr(os, 'sched_setscheduler') or not hasattr(os, 'SCHED_FIFO'):
        return f'WARNING: SCHED_FIFO is not available on this platform; {HOW_TO_ALLOW}'
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not lo <= priority <= hi:
        raise ValueError(f'realtime priority {priority} must be in 0 (off) or {lo}..{hi}')
    done, errors = _set_fifo(priority, threads)
    memory = _lock_memory() if lock_memory else ''
    problems = errors[:1] + ([memory] if memory else [])
    if errors and done == 0:
        return (f'WARNING: SCHED_FIFO {priority} not set ({"; ".join(problems)}); '
                f'{HOW_TO_ALLOW}')
    text = f'SCHED_FIFO {priority} on {done} threads'
    text += f' ({", ".join(t + "*" for t in threads)})' if threads is not None else ''
    text += ', memory locked' if lock_memory and not memory else ''
    if problems:
        return f'WARNING: {text}, but {"; ".join(problems)}; {HOW_TO_ALLOW}'
    return text


def apply_logged(logger, priority: int, lock_memory: bool = True,
                 threads: Optional[Sequence[str]] = None) -> str:
    """`apply(...)` for a built node, its outcome logged on `logger` (WARN if refused)."""
    text = apply(int(priority), lock_memory, threads)
    (logger.warn if text.startswith('WARNING') else logger.info)(f'realtime: {text}')
    return text
