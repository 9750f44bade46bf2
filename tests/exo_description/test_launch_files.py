"""The launch files of exo_description, checked without the launch packages.

Each file is parsed with `ast`: it must be a Python launch description, start only executables
that the packages declare, read the scenario YAML the demo reads, and, for every variant that
`demo/scenarios.py` runs from that YAML, start the same nodes with the same parameters when the
variant's overrides are given as launch arguments. Conditions and PythonExpression defaults are
evaluated here by a small interpreter of the few launch constructs the files use.
"""
from __future__ import annotations

import ast
import importlib.util
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_DIR = ROOT / 'exo_description' / 'launch'
SCENARIO_DIR = ROOT / 'exo_description' / 'config' / 'scenarios'
SCENARIO_FILES = ('paper000_circle', 'paper000_circle_can', 'paper001_reach', 'paper002_cable')
LAUNCH_FILES = tuple(f'{s}.launch.py' for s in SCENARIO_FILES) + ('bringup.launch.py',)
RECORDER = ('exo_msgs_py', 'bag_record')


# --- a reader of the launch constructs the files use --------------------------------------

@dataclass
class Argument:
    name: str
    default: Optional[ast.expr]
    choices: Optional[list]


@dataclass
class NodeAction:
    package: str
    executable: str
    name: str
    yaml_file: bool                               # the scenario YAML is the first parameter
    overrides: dict = field(default_factory=dict)  # param -> (launch argument, value type)
    condition: Optional[ast.expr] = None


def _kw(call: ast.Call, key: str) -> Optional[ast.expr]:
    return next((k.value for k in call.keywords if k.arg == key), None)


def _func_name(node: ast.AST) -> str:
    if isinstance(node, ast.Call):
        f = node.func
        return f.id if isinstance(f, ast.Name) else getattr(f, 'attr', '')
    return ''


def _const(node: Optional[ast.expr]) -> Any:
    return node.value if isinstance(node, ast.Constant) else None


def _launch_config_name(node: ast.expr, aliases: dict) -> Optional[str]:
    """Name of LaunchConfiguration('x') or of a local variable bound to one."""
    if isinstance(node, ast.Name) and node.id in aliases:
        return aliases[node.id]
    if _func_name(node) == 'LaunchConfiguration':
        return _const(node.args[0])
    return None


@dataclass
class LaunchFile:
    path: Path
    tree: ast.Module
    constants: dict
    arguments: dict
    nodes: list
    aliases: dict

    @classmethod
    def parse(cls, path: Path) -> 'LaunchFile':
        tree = ast.parse(path.read_text(), filename=str(path))
        constants = {}
        for stmt in tree.body:
            if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and \
                    isinstance(stmt.targets[0], ast.Name):
                try:
                    constants[stmt.targets[0].id] = ast.literal_eval(stmt.value)
                except ValueError:
                    pass
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign) and len(node.targets) == 1 and \
                    isinstance(node.targets[0], ast.Name) and \
                    _func_name(node.value) == 'LaunchConfiguration':
                aliases[node.targets[0].id] = _const(node.value.args[0])
        arguments, nodes = {}, []
        for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
            if _func_name(call) == 'DeclareLaunchArgument':
                choices = _kw(call, 'choices')
                arguments[_const(call.args[0])] = Argument(
                    _const(call.args[0]), _kw(call, 'default_value'),
                    ast.literal_eval(choices) if choices is not None else None)
            elif _func_name(call) == 'Node':
                nodes.append(cls._node(call, aliases))
        return cls(path, tree, constants, arguments, nodes, aliases)

    @staticmethod
    def _node(call: ast.Call, aliases: dict) -> NodeAction:
        params = _kw(call, 'parameters')
        items = params.elts if isinstance(params, ast.List) else []
        yaml_file = bool(items) and isinstance(items[0], ast.Name) and items[0].id == 'params'
        overrides = {}
        for item in items:
            if not isinstance(item, ast.Dict):
                continue
            for k, v in zip(item.keys, item.values):
                if _func_name(v) == 'ParameterValue':
                    vtype = _kw(v, 'value_type')
                    overrides[_const(k)] = (_launch_config_name(v.args[0], aliases),
                                            vtype.id if isinstance(vtype, ast.Name) else 'str')
        return NodeAction(_const(_kw(call, 'package')), _const(_kw(call, 'executable')),
                          _const(_kw(call, 'name')), yaml_file, overrides,
                          _kw(call, 'condition'))

    # evaluation of substitutions for given launch arguments
    def resolve(self, given: dict) -> dict:
        """Every launch configuration: given values, then defaults in declaration order."""
        values = dict(given)
        for name, arg in self.arguments.items():
            if name not in values:
                assert arg.default is not None, f'{self.path.name}: {name} has no default'
                values[name] = self.text(arg.default, values)
        return values

    def text(self, node: ast.expr, values: dict) -> str:
        if isinstance(node, ast.Constant):
            return str(node.value)
        if isinstance(node, ast.JoinedStr) or isinstance(node, ast.BinOp):
            return str(eval(compile(ast.Expression(node), '<f>', 'eval'), {}, self.constants))
        name = _launch_config_name(node, self.aliases)
        if name is not None:
            return values[name]
        if _func_name(node) == 'PythonExpression':
            parts = node.args[0].elts if isinstance(node.args[0], ast.List) else [node.args[0]]
            source = ''.join(self.text(p, values) for p in parts)
            return str(eval(source, {'time': time}))
        raise AssertionError(f'{self.path.name}: cannot evaluate {ast.dump(node)[:120]}')

    def started(self, node: NodeAction, values: dict) -> bool:
        if node.condition is None:
            return True
        assert _func_name(node.condition) == 'IfCondition', ast.dump(node.condition)[:120]
        return self.text(node.condition.args[0], values).strip().lower() in ('true', '1')


# --- oracles ------------------------------------------------------------------------------

def console_scripts(package: str) -> set:
    tree = ast.parse((ROOT / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if _const(k) == 'console_scripts':
                    return {s.split('=')[0].strip() for s in ast.literal_eval(v)}
    return set()


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def scenario_yaml(stem: str) -> dict:
    doc = yaml.safe_load((SCENARIO_DIR / f'{stem}.yaml').read_text())
    return {node: flatten(sec.get('ros__parameters', {})) for node, sec in doc.items()}


def typed(text: str, value_type: str) -> Any:
    if value_type == 'bool':
        assert text.lower() in ('true', 'false'), text
        return text.lower() == 'true'
    return {'float': float, 'int': int, 'str': str}[value_type](text)


def as_argument(value: Any) -> str:
    """How a user types a parameter value as a launch argument."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def demo_scenarios() -> list:
    spec = importlib.util.spec_from_file_location('demo_scenarios', ROOT / 'demo' / 'scenarios.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses resolve annotations through it
    spec.loader.exec_module(module)
    return module.scenarios(short=False)


@pytest.fixture(scope='module')
def launch_files() -> dict:
    return {name: LaunchFile.parse(LAUNCH_DIR / name) for name in LAUNCH_FILES}


# --- tests --------------------------------------------------------------------------------

def test_every_launch_file_defines_generate_launch_description_and_says_how_to_start(
        launch_files):
    assert sorted(p.name for p in LAUNCH_DIR.glob('*.launch.py')) == sorted(LAUNCH_FILES)
    for name, lf in launch_files.items():
        funcs = [s.name for s in lf.tree.body if isinstance(s, ast.FunctionDef)]
        assert 'generate_launch_description' in funcs, name
        doc = ast.get_docstring(lf.tree) or ''
        assert f'ros2 launch exo_description {name}' in doc, name
        assert 'ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger' in doc, name


def test_every_node_is_an_executable_its_package_declares(launch_files):
    scripts = {}
    for name, lf in launch_files.items():
        assert lf.nodes, name
        for node in lf.nodes:
            if node.package not in scripts:
                scripts[node.package] = console_scripts(node.package)
            assert node.executable in scripts[node.package], (name, node.package, node.executable)
            assert node.name == node.executable, (name, node.name)


def test_scenario_launch_files_read_the_yaml_the_demo_reads_and_start_its_sections(
        launch_files):
    for stem in SCENARIO_FILES:
        lf = launch_files[f'{stem}.launch.py']
        assert lf.constants.get('SCENARIO') == stem
        sections = scenario_yaml(stem)
        nodes = [n for n in lf.nodes if (n.package, n.executable) != RECORDER]
        assert sorted(n.name for n in nodes) == sorted(sections), stem
        for node in nodes:
            assert node.yaml_file, (stem, node.name)
            for param, (arg, _) in node.overrides.items():
                assert param in sections[node.name], (stem, node.name, param)
                assert arg in lf.arguments, (stem, param, arg)


def test_argument_defaults_are_the_yaml_values(launch_files):
    for stem in SCENARIO_FILES:
        lf = launch_files[f'{stem}.launch.py']
        sections = scenario_yaml(stem)
        defaults = lf.resolve({})
        for node in lf.nodes:
            for param, (arg, vtype) in node.overrides.items():
                assert typed(defaults[arg], vtype) == sections[node.name][param], \
                    (stem, node.name, param, defaults[arg])


def test_launch_starts_the_nodes_and_parameters_of_every_demo_variant(launch_files):
    checked = 0
    for sc in demo_scenarios():
        stem = Path(sc.params_file).stem
        lf = launch_files[f'{stem}.launch.py']
        exposed = {(n.name, p): (arg, vtype) for n in lf.nodes for p, (arg, vtype)
                   in n.overrides.items()}
        given = {}
        for node, extra in sc.overrides.items():
            for param, value in flatten(extra).items():
                arg = exposed.get((node, param), (None,))[0]
                if arg is not None and isinstance(lf.arguments[arg].default, ast.Constant):
                    # a switch the user types; derived defaults must follow by themselves
                    choices = lf.arguments[arg].choices
                    assert choices is None or as_argument(value) in choices, (sc.name, arg, value)
                    given[arg] = as_argument(value)
        values = lf.resolve(given)
        started = [n for n in lf.nodes if lf.started(n, values)]
        assert sorted(n.name for n in started) == sorted(sc.nodes), sc.name
        sections = scenario_yaml(stem)
        for node in started:
            effective = dict(sections[node.name])
            for param, (arg, vtype) in node.overrides.items():
                effective[param] = typed(values[arg], vtype)
            assert effective == flatten(sc.params(node.name)), (sc.name, node.name)
        checked += 1
    assert checked >= len(SCENARIO_FILES)


def test_recorder_is_off_unless_asked_and_gets_a_fresh_folder(launch_files):
    for name, lf in launch_files.items():
        recorders = [n for n in lf.nodes if (n.package, n.executable) == RECORDER]
        assert len(recorders) == 1, name
        assert not lf.started(recorders[0], lf.resolve({}))
        assert lf.started(recorders[0], lf.resolve({'record': 'true'}))
        first = lf.resolve({})['bag']
        assert re.fullmatch(r'[a-z0-9_]+_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d', first), (name, first)


def test_bringup_offers_every_robot_and_starts_the_allocator_for_cable4_only(launch_files):
    lf = launch_files['bringup.launch.py']
    robots = sorted(p.stem for p in (ROOT / 'exo_description' / 'urdf').glob('*.urdf'))
    assert sorted(lf.arguments['robot'].choices) == robots
    for arg in ('robot', 'mode', 'law', 'method'):
        assert arg in lf.arguments, arg
    allocator = next(n for n in lf.nodes if n.executable == 'cable_allocator')
    for robot in robots:
        assert lf.started(allocator, {'robot': robot}) == (robot == 'cable4'), robot
    names = {n.name for n in lf.nodes}
    assert {'description_publisher', 'hardware_bridge', 'joint_controller', 'planner',
            'cable_allocator'} <= names
