"""The suite's Jazzy node skeleton in one place: init, spin, clean shutdown, start-up errors.

`init` is rclpy.init after the suite's DDS set-up (`dds.configure_environment`, logged), with
the process set to stop (SIGINT, as Ctrl-C) when the process that started it dies
(`stop_with_parent`);
`spin` is `init` / `rclpy.spin` / `destroy_node` / `try_shutdown`, with Ctrl-C and external
shutdown as a normal end, a start-up error (bad parameter, unknown robot) as a fatal log line
and an exit code instead of a traceback, and the RuntimeError rclpy raises when a take is
interrupted by the shutdown signal treated as the end it is.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
from typing import Any, Callable, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from .dds import configure_environment, describe
from .errors import ExoError

__all__ = ['init', 'spin', 'ignore_stop_signals', 'stop_with_parent']

_PR_SET_PDEATHSIG = 1          # linux/prctl.h


def ignore_stop_signals() -> None:
    """From here on SIGINT and SIGTERM are ignored: a process that is already shutting down
    (closing its backend, flushing a bag) finishes that instead of dying half-way when a second
    signal comes (`ros2 launch` signals every process again as each required one exits)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:      # not the main thread: leave the handlers alone
            pass


def stop_with_parent(sig: int = signal.SIGINT) -> bool:
    """Have the kernel send `sig` to this process when its parent exits (Linux
    PR_SET_PDEATHSIG): a node whose `ros2 launch` or `ros2 run` was SIGTERMed or SIGKILLed
    stops as on Ctrl-C instead of running on as an orphan (a bridge holding an arm with nobody
    watching). False where the kernel call is not available."""
    if not sys.platform.startswith('linux'):
        return False
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    parent = os.getppid()
    if prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return False
    if os.getppid() != parent:      # the parent died before the call took effect
        os.kill(os.getpid(), sig)
    return True


def init(args: Optional[Sequence[str]] = None, **kwargs: Any) -> None:
    """rclpy.init for a suite process after the DDS set-up for its discovery range, logged once;
    the process stops with its parent (`stop_with_parent`)."""
    stop_with_parent()
    configure_environment()
    rclpy.init(args=args, **kwargs)
    rclpy.logging.get_logger('exo_msgs_py.dds').info(describe())


def spin(factory: Callable[[], Node], name: str, args: Optional[Sequence[str]] = None,
         start_errors: Tuple[Type[BaseException], ...] = (ExoError,),
         exit_code: int = 1) -> None:
    """Build the node with `factory` and spin it until shutdown; exit `exit_code` on a start error."""
    init(args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except start_errors as err:
        if node is not None or not rclpy.ok():
            raise
        rclpy.logging.get_logger(name).fatal(f'cannot start: {err}')
        raise SystemExit(exit_code) from None
    except RuntimeError:
        if rclpy.ok():
            raise
    finally:
        ignore_stop_signals()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
