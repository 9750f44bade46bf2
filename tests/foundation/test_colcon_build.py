"""The five packages build with colcon exactly as a ROS 2 user's workspace would build them.

`ros2 run PKG EXE` looks up share/ament_index/resource_index/packages/PKG under a prefix of
AMENT_PREFIX_PATH and runs PREFIX/lib/PKG/EXE; this test checks both for every console script,
then starts one installed executable from the colcon install for a smoke run. colcon (and
rosdep, bloom) only see a ROS package through a package.xml that parses as format 3, so that
is checked first, with catkin_pkg as they do.
"""
import configparser
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package
from std_msgs.msg import String

from exo_msgs_py import qos, topics

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ('exo_msgs_py', 'exo_description', 'exo_planner', 'exo_controller', 'exo_hardware')
COLCON = Path(sys.executable).parent / 'colcon'


def console_scripts(pkg: str) -> list:
    text = (ROOT / pkg / 'setup.py').read_text()
    return re.findall(r"'(\w+) = [\w.]+:\w+'", text)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp('colcon_ws')
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, ws / 'src' / pkg,
                        ignore=shutil.ignore_patterns('*.egg-info', '__pycache__', 'build'))
    env = dict(os.environ, COLCON_HOME=str(ws / '.colcon'))
    result = subprocess.run([str(COLCON), 'build', '--event-handlers', 'console_cohesion+'],
                            cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}\n{result.stderr}'
    return ws


def test_every_package_xml_parses_as_format_3():
    for pkg in PACKAGES:
        manifest = parse_package(str(ROOT / pkg / 'package.xml'))   # raises on malformed XML
        manifest.validate()
        assert manifest.name == pkg
        assert manifest.package_format == 3
        assert [e.content for e in manifest.exports if e.tagname == 'build_type'] == ['ament_python']


def test_colcon_lists_every_package_as_ament_python(tmp_path):
    env = dict(os.environ, COLCON_HOME=str(tmp_path / '.colcon'))
    result = subprocess.run([str(COLCON), 'list', '--paths', *[str(ROOT / p) for p in PACKAGES]],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    listed = {}
    for line in result.stdout.splitlines():
        name, _path, kind = line.split('\t')
        listed[name] = kind
    assert listed == {pkg: '(ros.ament_python)' for pkg in PACKAGES}, result.stdout


def test_every_package_declares_ament_python_and_installs_scripts_to_lib():
    for pkg in PACKAGES:
        assert '<build_type>ament_python</build_type>' in (ROOT / pkg / 'package.xml').read_text()
        assert '<package format="3">' in (ROOT / pkg / 'package.xml').read_text()
        cfg = configparser.ConfigParser()
        cfg.read(ROOT / pkg / 'setup.cfg')
        assert cfg['install']['install_scripts'] == f'$base/lib/{pkg}'
        assert (ROOT / pkg / 'resource' / pkg).is_file()
        assert console_scripts(pkg), f'{pkg} declares no console script'


@pytest.mark.slow
def test_colcon_build_lays_out_what_ros2_run_looks_up(workspace):
    install = workspace / 'install'
    for pkg in PACKAGES:
        marker = install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        assert marker.is_file(), f'{marker} missing: ros2 run would not find {pkg}'
        assert (install / pkg / 'share' / pkg / 'package.xml').is_file()
        for exe in console_scripts(pkg):
            path = install / pkg / 'lib' / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), f'{path} is not an executable'
    # the Fast DDS profiles exo_msgs_py.dds points suite processes at are package data
    for source in sorted((ROOT / 'exo_msgs_py' / 'exo_msgs_py').glob('*.xml')):
        profiles = list(install.glob(f'exo_msgs_py/lib/python3*/site-packages/exo_msgs_py/{source.name}'))
        assert len(profiles) == 1, f'the Fast DDS profile {source.name} is not installed with exo_msgs_py'
    result = subprocess.run([str(COLCON), 'list'], cwd=workspace, capture_output=True, text=True,
                            env=dict(os.environ, COLCON_HOME=str(workspace / '.colcon')), timeout=120)
    assert result.returncode == 0, result.stderr
    kinds = {line.split('\t')[0]: line.split('\t')[2] for line in result.stdout.splitlines()}
    assert kinds == {pkg: '(ros.ament_python)' for pkg in PACKAGES}, result.stdout


@pytest.mark.slow
@pytest.mark.ros
def test_colcon_installed_executable_runs(workspace, ros):
    install = workspace / 'install'
    site = sorted(install.glob('*/lib/python3.11/site-packages'))
    ros.env['PYTHONPATH'] = os.pathsep.join([str(s) for s in site] + [ros.env.get('PYTHONPATH', '')])
    ros.env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(install / p) for p in PACKAGES] + [ros.env.get('AMENT_PREFIX_PATH', '')])
    exe = install / 'exo_description' / 'lib' / 'exo_description' / 'description_publisher'
    ros.start_argv('description_publisher', [str(exe), '--ros-args', '-p', 'robot:=rehab4'])
    msg = ros.wait_for_message(String, topics.ROBOT_DESCRIPTION, qos.DESCRIPTION, timeout_s=60)
    assert '<robot' in msg.data and 'rehab4' in msg.data


def test_second_set_up_run_would_not_reinstall():
    """`make` sees the venv stamp as newer than every set-up file, so nothing is reinstalled."""
    result = subprocess.run(['make', '-q', '.venv/.installed'], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, 'make would reinstall .venv although nothing changed'
