"""Test-only operator process on the workstation: enable the bridge and send paper 001's goal.

Run inside the workstation namespace (the test process is outside both). Waits for the
bridge's joint_states, a steady joint_command stream and the recorder on every recorded
topic, calls hardware_bridge/enable, publishes the goal point to the controller, and returns
once the bridge's clock shows `--motion-s` seconds since the arm started to move. Prints one
line per step; exits 1 with the step that timed out.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Callable

import numpy as np
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import array_to_point_stamped
from exo_msgs_py.node import init as ros_init


class StepTimeout(Exception):
    """A step did not happen within its deadline; the message names it."""


def _wait(node, condition: Callable[[], Any], timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise StepTimeout(f'timed out after {timeout_s:g} s waiting for {what}')
        rclpy.spin_once(node, timeout_sec=0.02)


def _stamp(msg: JointState) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def run(node, opts: argparse.Namespace) -> None:
    """The operator's steps, each with a generous deadline."""
    states: list = []
    commands: list = []
    node.create_subscription(JointState, topics.JOINT_STATES, states.append, qos.STATE)
    node.create_subscription(JointState, topics.JOINT_COMMAND, commands.append, qos.COMMAND)
    _wait(node, lambda: states, 60.0, 'joint_states from the bridge on the other host')
    print('joint_states arrive', flush=True)
    _wait(node, lambda: len(commands) >= 20, 60.0, 'a steady joint_command stream')

    def recorder_ready() -> bool:
        try:
            pairs = node.get_subscriber_names_and_types_by_node(opts.recorder, '/')
        except _rclpy.NodeNameNonExistentError:   # not discovered from this host yet
            return False
        names = {n for n, _ in pairs}
        return all(f'/{t}' in names for t in opts.record)
    _wait(node, recorder_ready, 60.0, f'{opts.recorder} on every one of {opts.record}')
    print('recorder subscribed', flush=True)
    client = node.create_client(Trigger, topics.SRV_ENABLE)
    _wait(node, client.service_is_ready, 60.0, f'service {topics.SRV_ENABLE} across hosts')
    future = client.call_async(Trigger.Request())
    response = _wait(node, lambda: future.result() if future.done() else None, 30.0,
                     f'the response of {topics.SRV_ENABLE}')
    if not response.success:
        raise StepTimeout(f'enable failed: {response.message}')
    print('bridge enabled', flush=True)
    goal = array_to_point_stamped(opts.goal)
    pub = node.create_publisher(type(goal), topics.GOAL_POINT, qos.GOAL)
    _wait(node, lambda: pub.get_subscription_count() >= 1, 30.0, 'the controller on goal_point')
    q0 = np.asarray(states[-1].position)
    pub.publish(goal)
    _wait(node, lambda: np.max(np.abs(np.asarray(states[-1].position) - q0)) > 1e-3, 30.0,
          'the arm to start moving towards the goal point')
    t_start = _stamp(states[-1])
    print('arm moving', flush=True)
    _wait(node, lambda: _stamp(states[-1]) >= t_start + opts.motion_s,
          opts.motion_s * 4 + 60.0, f'{opts.motion_s:g} s of motion on the bridge clock')
    print('motion done', flush=True)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument('--goal', type=float, nargs=3, required=True, metavar=('X', 'Y', 'Z'))
    p.add_argument('--motion-s', type=float, required=True)
    p.add_argument('--record', nargs='+', required=True, help='topics the recorder must be on')
    p.add_argument('--recorder', default='bag_recorder', help="the recorder's node name")
    opts = p.parse_args()
    ros_init()
    node = rclpy.create_node('multihost_trigger')
    try:
        run(node, opts)
    except StepTimeout as err:
        print(f'FAILED: {err}', flush=True)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
