"""The launch files, read as source (the `launch` package is not installed here): every process
they start is a `required_node`, whose exit shuts the whole launch down, and bringup gives
goal_point one owner."""
import ast
from pathlib import Path

import pytest

LAUNCH = Path(__file__).resolve().parents[2] / 'exo_description' / 'launch'
FILES = sorted(LAUNCH.glob('*.launch.py'))


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def test_there_are_launch_files():
    assert len(FILES) == 5


@pytest.mark.parametrize('path', FILES, ids=[p.name for p in FILES])
def test_every_process_is_required(path):
    tree = ast.parse(path.read_text())
    required = _calls(tree, 'required_node')
    assert required, f'{path.name} starts no required_node'
    assert not _calls(tree, 'Node') and not _calls(tree, 'ExecuteProcess'), \
        f'{path.name} starts a process whose exit would not end the launch'


def test_required_node_shuts_the_launch_down_on_exit():
    source = (LAUNCH.parent / 'exo_description' / 'launching.py').read_text()
    tree = ast.parse(source)
    call = next(c for c in _calls(tree, 'action'))
    on_exit = next(k.value for k in call.keywords if k.arg == 'on_exit')
    assert getattr(on_exit.func, 'id', None) == '_shut_down'
    # which emits a Shutdown unless the launch already shuts down
    shut_down = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
                     and n.name == '_shut_down')
    inner = next(n for n in ast.walk(shut_down) if isinstance(n, ast.FunctionDef)
                 and n.name == 'on_exit')
    assert ast.unparse(inner.body[-1]) == \
        'return None if context.is_shutdown else [Shutdown(reason=reason)]'
    # the same call makes the plain and the lifecycle nodes
    assigned = {ast.unparse(n.value) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                and any(getattr(t, 'id', None) == 'action' for t in n.targets)}
    assert assigned == {'Node', 'LifecycleNode'}


def test_the_lifecycle_nodes_are_the_managed_executables():
    """hardware_bridge and joint_controller are rclpy LifecycleNodes; launch must know them as such."""
    from exo_description.launching import LIFECYCLE_EXECUTABLES
    import exo_controller.nodes.joint_controller as jc
    import exo_hardware.nodes.hardware_bridge as hb
    from rclpy.lifecycle import LifecycleNode
    assert set(LIFECYCLE_EXECUTABLES) == {'hardware_bridge', 'joint_controller'}
    assert issubclass(hb.HardwareBridge, LifecycleNode)
    assert issubclass(jc.JointController, LifecycleNode)
    for path in FILES:
        started = {getattr(k.value, 'value', None) for c in _calls(ast.parse(path.read_text()),
                                                                   'required_node')
                   for k in c.keywords if k.arg == 'executable'}
        assert set(LIFECYCLE_EXECUTABLES) <= started, path.name


def test_bringup_passes_autostart_to_both_lifecycle_nodes():
    source = (LAUNCH / 'bringup.launch.py').read_text()
    assert "DeclareLaunchArgument('autostart', default_value='true'" in source
    assert "managed = {'autostart': arg['autostart'] == 'true'}" in source
    assert source.count('**managed') == 2


def test_bringup_moves_the_planner_off_goal_point_under_vsdh():
    tree = ast.parse((LAUNCH / 'bringup.launch.py').read_text())
    planner = next(c for c in _calls(tree, 'required_node')
                   if any(k.arg == 'executable' and getattr(k.value, 'value', None) == 'planner'
                          for k in c.keywords))
    assert any(k.arg == 'remappings' for k in planner.keywords)
    assert "('goal_point', 'planner/goal_point')" in ast.unparse(tree)


def test_bringups_default_law_comes_from_the_controllers_yaml():
    """bringup without law:= reads the robot's default (the YAML files start with '/**')."""
    from exo_description.launching import controller_law
    config = LAUNCH.parents[1] / 'exo_controller' / 'config'
    assert controller_law('rehab4', '', config) == 'vsdh'
    assert controller_law('cable4', '', config) == 'computed_torque'
    assert controller_law('industrial6', '', config) == 'computed_torque'
    assert controller_law('rehab4', 'pd_gravity', config) == 'pd_gravity'
