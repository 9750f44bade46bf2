"""The launch files, read as source (the `launch` package is not installed here): every process
they start is a `required_node`, whose exit shuts the whole launch down, and bringup gives
goal_point one owner."""
import ast
import sys
import types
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
    # plain and lifecycle nodes alike
    calls = _calls(tree, 'Node') + _calls(tree, 'LifecycleNode')
    assert len(calls) == 2
    for call in calls:
        assert ast.unparse(next(k.value for k in call.keywords if k.arg == 'on_exit')) == 'on_exit'
    assigned = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                    and any(getattr(t, 'id', None) == 'on_exit' for t in n.targets))
    assert getattr(assigned.value.func, 'id', None) == '_shut_down'


class _FakeContext:
    """What on_exit reads of launch's LaunchContext: is_shutdown, locals, extend_globals."""

    def __init__(self):
        self.is_shutdown = False
        self._globals = {}

    def get_locals_as_dict(self):
        return dict(self._globals)

    def extend_globals(self, extensions):
        self._globals.update(extensions)


@pytest.fixture
def launching_with_fake_launch(monkeypatch):
    """exo_description.launching with a stand-in `launch.actions.Shutdown` (no launch here)."""
    actions = types.ModuleType('launch.actions')
    actions.Shutdown = lambda reason: ('Shutdown', reason)
    package = types.ModuleType('launch')
    package.actions = actions
    monkeypatch.setitem(sys.modules, 'launch', package)
    monkeypatch.setitem(sys.modules, 'launch.actions', actions)
    from exo_description import launching
    return launching


def test_only_the_first_required_exit_asks_for_the_shutdown(launching_with_fake_launch):
    # a SIGINT to the process group stops the bridge and the controller together: both exits
    # reach the launch before it has processed the first Shutdown
    ctx = _FakeContext()
    bridge = launching_with_fake_launch._shut_down('hardware_bridge exited')
    controller = launching_with_fake_launch._shut_down('joint_controller exited')
    assert bridge(None, ctx) == [('Shutdown', 'hardware_bridge exited')]
    assert controller(None, ctx) is None
    assert bridge(None, ctx) is None


def test_no_shutdown_from_an_exit_while_the_launch_shuts_down(launching_with_fake_launch):
    ctx = _FakeContext()
    ctx.is_shutdown = True
    assert launching_with_fake_launch._shut_down('bridge exited')(None, ctx) is None


def test_the_launch_drives_the_lifecycle_nodes_start_up():
    """Own autostart off; the launch configures both, and the outcome of that configure (one
    handler, once) decides what follows, all behind the autostart launch argument."""
    from exo_description.launching import ACTIVATED_AT_START
    assert ACTIVATED_AT_START == ('joint_controller',)
    source = (LAUNCH.parent / 'exo_description' / 'launching.py').read_text()
    assert "kwargs['parameters'] = [*kwargs.get('parameters', []), {'autostart': False}]" in source
    start_up = next(n for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef)
                    and n.name == '_start_up')
    text = ast.unparse(start_up)
    assert "IfCondition(LaunchConfiguration('autostart', default='true'))" in text
    assert text.count('condition=enabled') == 2
    assert 'transition_id=Transition.TRANSITION_CONFIGURE' in text
    handler = next(n for n in _calls(start_up, 'OnStateTransition'))
    handler_text = ast.unparse(handler)
    assert "start_state='configuring'" in handler_text and 'goal_state' not in \
        handler_text.split('entities')[0]
    assert 'handle_once=True' in handler_text and 'next_step(' in handler_text


def test_a_configured_controller_is_activated_and_the_bridge_is_not(launching_with_fake_launch):
    ctx = _FakeContext()
    controller = launching_with_fake_launch._after_configure('joint_controller', 'ACTIVATE')
    bridge = launching_with_fake_launch._after_configure('hardware_bridge')
    assert controller('inactive', ctx) == ['ACTIVATE']
    assert bridge('inactive', ctx) is None


def test_a_failed_configure_shuts_the_launch_down(launching_with_fake_launch):
    # on_configure FAILURE: configuring -> unconfigured (a CAN bus that is not there)
    ctx = _FakeContext()
    bridge = launching_with_fake_launch._after_configure('hardware_bridge')
    assert bridge('unconfigured', ctx) == [
        ('Shutdown', 'hardware_bridge failed to configure: a required process of this launch')]
    # and once only, also with the controller's failing too
    controller = launching_with_fake_launch._after_configure('joint_controller', 'ACTIVATE')
    assert controller('errorprocessing', ctx) is None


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


def test_bringup_declares_autostart():
    source = (LAUNCH / 'bringup.launch.py').read_text()
    assert "DeclareLaunchArgument('autostart', default_value='true'" in source


def test_bringup_takes_the_planner_method_per_robot():
    tree = ast.parse((LAUNCH / 'bringup.launch.py').read_text())
    calls = _calls(tree, 'planner_method')
    assert len(calls) == 1
    assert [ast.unparse(a) for a in calls[0].args] == ["arg['robot']", "arg['method']"]
