"""`--help` for the suite's node executables, answered before rclpy is initialised.

A node's parameters are declared from one table in its module; `node_help` prints that table
(name, default, description) so `ros2 run PKG EXE --help` says what the node takes without
creating a node or touching DDS. This module imports no rclpy.
"""
from __future__ import annotations

import sys
import textwrap
from typing import Iterable, Optional, Sequence, Tuple

__all__ = ['wants_help', 'ros_parameter', 'format_help', 'node_help']

_HELP = ('-h', '--help')


def _user_args(argv: Sequence[str]) -> list:
    """The arguments outside `--ros-args ... [--]` spans (rclpy's own syntax)."""
    out, in_ros = [], False
    for arg in argv:
        if arg == '--ros-args':
            in_ros = True
        elif in_ros and arg == '--':
            in_ros = False
        elif not in_ros:
            out.append(arg)
    return out


def wants_help(argv: Optional[Sequence[str]] = None) -> bool:
    """True when -h or --help is among the non-ROS arguments of `argv` (default sys.argv)."""
    return any(a in _HELP for a in _user_args(sys.argv[1:] if argv is None else argv))


def ros_parameter(argv: Optional[Sequence[str]], name: str) -> Optional[str]:
    """The value of `-p name:=VALUE` (or `--param`) inside the ROS arguments of `argv`, if given."""
    args = list(sys.argv[1:] if argv is None else argv)
    value, in_ros = None, False
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif in_ros and arg == '--':
            in_ros = False
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(args):
            key, sep, text = args[i + 1].partition(':=')
            if sep and key == name:
                value = text
    return value


def _show(value: object) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_show(v) for v in value) + ']'
    return str(value)


def format_help(package: str, executable: str, summary: str,
                parameters: Iterable[Tuple[str, object, str]], defaults_note: str = '') -> str:
    """Usage text: the command line, `summary`, then every parameter with default and description."""
    lines = [f'usage: ros2 run {package} {executable} [--ros-args -p NAME:=VALUE ... '
             f'| --params-file FILE]', '']
    lines += textwrap.wrap(' '.join(summary.split()), 96) + ['']
    lines.append('parameters' + (f' ({defaults_note})' if defaults_note else '') + ':')
    for name, default, description in parameters:
        lines.append(f'  {name} (default: {_show(default)})')
        lines += textwrap.wrap(' '.join(description.split()), 92, initial_indent='      ',
                               subsequent_indent='      ')
    return '\n'.join(lines) + '\n'


def node_help(package: str, executable: str, summary: str,
              parameters: Iterable[Tuple[str, object, str]], defaults_note: str = '') -> int:
    """Print `format_help(...)` to stdout and return the exit code 0."""
    sys.stdout.write(format_help(package, executable, summary, parameters, defaults_note))
    sys.stdout.flush()
    return 0
