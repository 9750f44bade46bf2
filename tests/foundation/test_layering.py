"""Package layering: a package's modules use only the suite packages its package.xml depends on.

exo_msgs_py is the bottom package: nothing under exo_msgs_py/exo_msgs_py may import
exo_description, exo_controller, exo_planner or exo_hardware, not lazily inside a function and
not by name through importlib. The sources are parsed with ast: `import` and `from` statements
anywhere, and string constants that name a suite module (what importlib would be handed); a
docstring or comment that merely mentions a package does not count.
"""
import ast
import re
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ('exo_msgs_py', 'exo_description', 'exo_controller', 'exo_planner', 'exo_hardware')
_MODULE_NAME = re.compile(r'(exo_\w+)(\.\w+)*')


def _docstring_nodes(tree: ast.AST) -> set:
    """ids of the docstring constants of the module, its classes and its functions."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                found.add(id(body[0].value))
    return found


def suite_references(source: str) -> list:
    """(line, package) for every suite package that `source` imports or names as a module."""
    tree = ast.parse(source)
    docstrings = _docstring_nodes(tree)
    refs = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and id(node) not in docstrings):
            match = _MODULE_NAME.fullmatch(node.value)
            names = [match.group(0)] if match else []
        for name in names:
            top = name.split('.')[0]
            if top in PACKAGES:
                refs.append((node.lineno, top))
    return refs


def package_references(package: str) -> dict:
    """{suite package: ['path:line', ...]} for the modules of `package` other than itself."""
    found = {}
    for path in sorted((ROOT / package / package).rglob('*.py')):
        for line, top in suite_references(path.read_text()):
            if top != package:
                found.setdefault(top, []).append(f'{path.relative_to(ROOT)}:{line}')
    return found


def declared_suite_dependencies(package: str) -> set:
    """The suite packages among the exec/build dependencies of `package`'s package.xml."""
    manifest = parse_package(str(ROOT / package / 'package.xml'))
    deps = manifest.exec_depends + manifest.build_depends + manifest.build_export_depends
    return {d.name for d in deps} & set(PACKAGES)


def test_the_checker_sees_lazy_and_importlib_imports_but_not_prose():
    source = '''"""Mentions exo_controller in a docstring: fine."""
import numpy as np
from . import conversions
from exo_msgs_py import qos
import exo_hardware.sim as sim


def f():
    """exo_planner in prose is fine too."""
    from exo_controller.joint_control import JointControlLoop
    import importlib
    for module in ('exo_description', 'exo_description.model'):
        importlib.import_module(module)
    return 'robot exo_planner not found'   # a sentence, not a module name
'''
    assert sorted(suite_references(source)) == [
        (4, 'exo_msgs_py'), (5, 'exo_hardware'), (10, 'exo_controller'),
        (12, 'exo_description'), (12, 'exo_description')]


def test_exo_msgs_py_imports_no_package_above_it():
    assert declared_suite_dependencies('exo_msgs_py') == set()
    assert package_references('exo_msgs_py') == {}


@pytest.mark.parametrize('package', PACKAGES)
def test_a_package_uses_only_the_suite_packages_its_package_xml_declares(package):
    undeclared = {top: where for top, where in package_references(package).items()
                  if top not in declared_suite_dependencies(package)}
    assert not undeclared, (f'{package} uses suite packages its package.xml does not declare '
                            f'(exec_depend): {undeclared}')
