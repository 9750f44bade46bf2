"""What the suite's launch files share: required nodes and the controller's default law.

`required_node` needs `launch` and `launch_ros` (a ROS 2 install has them; the suite's nodes do
not use them, so they are imported when it is called): a node that fails to start or dies --
the hardware_bridge above all -- shuts every other process of the launch down, so no
controller keeps publishing torques to an arm whose bridge is gone.

The managed nodes (hardware_bridge, joint_controller) are launch_ros LifecycleNodes started with
their own `autostart` off: the launch drives their transitions with ChangeState events. It
configures both (the bridge's drives boot, DISABLED) and then activates the controller; the
bridge's activation (power to the motors) stays the operator's. With the launch argument
`autostart:=false` it sends none, and both wait unconfigured for `ros2 lifecycle set`.
"""
from __future__ import annotations

from pathlib import Path
import yaml

__all__ = ['LIFECYCLE_EXECUTABLES', 'ACTIVATED_AT_START', 'required_node', 'controller_law']

# the executables that are rclpy lifecycle nodes (configure / activate / deactivate / cleanup)
LIFECYCLE_EXECUTABLES = ('hardware_bridge', 'joint_controller')
# those the launch also activates once configured (never the bridge: that enables the motors)
ACTIVATED_AT_START = ('joint_controller',)


def required_node(**kwargs):
    """A launch_ros Node (same arguments) whose exit, for any reason, shuts the launch down. For
    the LIFECYCLE_EXECUTABLES: a LifecycleNode (namespace '' unless given, own autostart off)
    with the launch's start-up transitions, all in one GroupAction."""
    from launch_ros.actions import LifecycleNode, Node
    executable = kwargs.get('executable')
    name = kwargs.get('name') or executable or 'a node'
    on_exit = _shut_down(f'{name} exited: a required process of this launch')
    if executable not in LIFECYCLE_EXECUTABLES:
        return Node(on_exit=on_exit, **kwargs)
    from launch.actions import GroupAction
    condition = kwargs.pop('condition', None)
    kwargs.setdefault('namespace', '')
    kwargs['parameters'] = [*kwargs.get('parameters', []), {'autostart': False}]
    node = LifecycleNode(on_exit=on_exit, **kwargs)
    return GroupAction([node, *_start_up(node, name, executable in ACTIVATED_AT_START)],
                       scoped=False, condition=condition)


def _start_up(node, name: str, activate: bool) -> list:
    """configure (and then activate) `node` unless the launch argument autostart is false; a
    failed configure shuts the launch down, as a required process that exits does."""
    from launch.actions import EmitEvent, OpaqueFunction, RegisterEventHandler
    from launch.conditions import IfCondition
    from launch.events import matches_action
    from launch.substitutions import LaunchConfiguration
    from launch_ros.event_handlers import OnStateTransition
    from launch_ros.events.lifecycle import ChangeState
    from lifecycle_msgs.msg import Transition

    enabled = IfCondition(LaunchConfiguration('autostart', default='true'))

    def change(transition: int):
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                           transition_id=transition))
    next_step = _after_configure(name, change(Transition.TRANSITION_ACTIVATE) if activate
                                 else None)
    # once: the launch's own configure (the node's autostart is off), not a later one by a user
    return [RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=node, start_state='configuring',
                entities=[OpaqueFunction(function=lambda context: next_step(
                    context.locals.event.goal_state, context))],
                handle_once=True), condition=enabled),
            EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                        transition_id=Transition.TRANSITION_CONFIGURE),
                      condition=enabled)]


def _after_configure(name: str, activate_action=None):
    """What follows the launch's configure of `name`, from the state it ended in: `inactive` ->
    `activate_action` (if any); anything else (on_configure failed, e.g. a CAN bus that is not
    there) -> the launch's Shutdown."""
    shut_down = _shut_down(f'{name} failed to configure: a required process of this launch')

    def next_step(goal_state: str, context):
        if goal_state == 'inactive':
            return None if activate_action is None else [activate_action]
        return shut_down(None, context)
    return next_step


# set in the launch context once a required process's exit has asked for the shutdown
_SHUTDOWN_SENT = 'exo_required_exit_shutdown_sent'


def _shut_down(reason: str):
    """on_exit of a required process: shut the launch down, unless it already is or another
    required process's exit already asked for it. (A Shutdown per process exiting made
    launch_ros log "Cannot shutdown a ROS adapter that is not running" for each after the
    first: nodes stopped together by a SIGINT to the process group exit before the launch has
    processed the first Shutdown.)"""
    from launch.actions import Shutdown

    def on_exit(event, context):
        if context.is_shutdown or context.get_locals_as_dict().get(_SHUTDOWN_SENT):
            return None
        context.extend_globals({_SHUTDOWN_SENT: True})
        return [Shutdown(reason=reason)]
    return on_exit


# the planner's method for point goals where its own default (zd) does not suit the robot:
# cable4's ZD line from its resting pose (elbow nearly straight) crosses the workspace at 0.98 of
# the velocity limits and is tracked 0.3 rad off in the offline loop (the bridge's supervisor
# stops it as a runaway); paper 002's polynomial plans in joint space with tensions kept feasible
PLANNER_METHODS = {'cable4': 'poly_nullspace'}


def planner_method(robot: str, method: str) -> str:
    """The planner's `method`: the given one, else PLANNER_METHODS' for `robot`, else '' (the
    planner's own default)."""
    return method or PLANNER_METHODS.get(robot, '')


def controller_law(robot: str, law: str, config_dir: Path) -> str:
    """The joint_controller's law: `law` if given, else the robot's default from
    `config_dir`/joint_controller_<robot>.yaml (the controller package's config folder)."""
    if law:
        return law
    doc = yaml.safe_load((Path(config_dir) / f'joint_controller_{robot}.yaml').read_text())
    for section in doc.values():          # '/**' or a node name: the one with ros__parameters
        if isinstance(section, dict) and 'law' in section.get('ros__parameters', {}):
            return section['ros__parameters']['law']
    raise KeyError(f'joint_controller_{robot}.yaml gives no law')
