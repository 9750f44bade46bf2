"""Every installed executable answers --help / -h with its usage and exits 0, creating no node.

A node's usage lists its parameters with their descriptions and defaults (from the robot's
YAML where the node reads one). rclpy is never initialised: the suite's start-up line about
DDS (`exo_msgs_py.node.init`) must not appear, and nothing may be logged.
"""
import subprocess

import pytest

from exo_msgs_py.cli import format_help, ros_parameter, wants_help
from ros_harness import find_executable

NODES = {
    ('exo_hardware', 'hardware_bridge'): ('robot', 'mode', 'command_timeout', 'can.interface',
                                          'supervisor.position_margin_rad'),
    ('exo_controller', 'joint_controller'): ('robot', 'law', 'vsdh.damping', 'command_timeout',
                                             'realtime_priority'),
    ('exo_controller', 'cable_allocator'): ('robot', 'method', 't_min', 't_max',
                                            'input_timeout_s'),
    ('exo_planner', 'planner'): ('robot', 'method', 'frame_id', 'gamma', 'circle.radius_m'),
    ('exo_description', 'description_publisher'): ('robot', 'frame_id', 'marker_rate_hz'),
}
TOOLS = [('exo_msgs_py', name) for name in ('bag_record', 'bag_play', 'bag_info', 'bag_repair')] + \
    [('exo_controller', 'bag_replay'), ('exo_planner', 'static_workspace')]


def run(package: str, executable: str, *args: str) -> subprocess.CompletedProcess:
    exe = find_executable(package, executable)
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=180,
                          stdin=subprocess.DEVNULL)


def assert_no_ros(result: subprocess.CompletedProcess) -> None:
    out = result.stdout + result.stderr
    assert 'DDS:' not in out, f'rclpy was initialised:\n{out}'
    assert '[INFO]' not in out and '[ERROR]' not in out and '[FATAL]' not in out, out


@pytest.mark.parametrize('package,executable', sorted(NODES))
def test_node_help_lists_parameters_with_defaults(package, executable):
    result = run(package, executable, '--help')
    assert result.returncode == 0, result.stdout + result.stderr
    assert_no_ros(result)
    out = result.stdout
    assert out.startswith(f'usage: ros2 run {package} {executable}'), out
    for name in NODES[(package, executable)]:
        assert f'\n  {name} (default: ' in out, f'{name} missing from the usage:\n{out}'
    assert out.count('(default: ') >= len(NODES[(package, executable)])


def test_short_help_and_help_after_ros_args_robot():
    result = run('exo_hardware', 'hardware_bridge', '-h', '--ros-args', '-p', 'robot:=cable4')
    assert result.returncode == 0, result.stdout + result.stderr
    assert_no_ros(result)
    assert 'hardware_bridge_cable4.yaml' in result.stdout
    assert "\n  robot (default: 'cable4')" in result.stdout


def test_joint_controller_help_defaults_come_from_the_robot_yaml():
    result = run('exo_controller', 'joint_controller', '--help')
    assert result.returncode == 0, result.stderr
    assert 'joint_controller_rehab4.yaml' in result.stdout
    # rehab4's file sets rate_hz 200 (the built-in default is different)
    assert '\n  rate_hz (default: 200.0)' in result.stdout, result.stdout


@pytest.mark.parametrize('package,executable', TOOLS)
def test_tool_help(package, executable):
    result = run(package, executable, '--help')
    assert result.returncode == 0, result.stdout + result.stderr
    assert_no_ros(result)
    assert result.stdout.startswith('usage:'), result.stdout


def test_wants_help_reads_only_the_non_ros_arguments():
    assert wants_help(['--help'])
    assert wants_help(['prog', '-h', '--ros-args', '-p', 'a:=1'])
    assert wants_help(['--ros-args', '-p', 'a:=1', '--', '--help'])
    assert not wants_help(['--ros-args', '-p', 'help:=1', '--help'])
    assert not wants_help(['prog', '--ros-args', '-p', 'robot:=rehab4'])
    assert not wants_help([])


def test_ros_parameter_finds_the_last_value_inside_ros_args():
    argv = ['--help', '--ros-args', '-p', 'robot:=cable4', '--param', 'robot:=rehab4']
    assert ros_parameter(argv, 'robot') == 'rehab4'
    assert ros_parameter(['-p', 'robot:=cable4'], 'robot') is None     # not a ROS argument
    assert ros_parameter(argv, 'mode') is None


def test_format_help_shows_every_row():
    text = format_help('pkg', 'exe', 'What it does.',
                       [('a', 1.5, 'first'), ('b', 'x', 'second'), ('c', [1.0, 2.0], 'third'),
                        ('d', True, 'fourth')], 'built-in defaults')
    assert text.startswith('usage: ros2 run pkg exe')
    for line in ("  a (default: 1.5)", "  b (default: 'x')", "  c (default: [1.0, 2.0])",
                 "  d (default: true)", 'parameters (built-in defaults):', 'What it does.'):
        assert line in text
