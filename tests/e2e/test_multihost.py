"""Across hosts: the bridge on the exoskeleton's computer, the other nodes on a workstation.

Two network namespaces joined by a veth pair (tests/e2e/multihost_netns.py) stand for the
two machines. Every ROS process runs inside one of them with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
(or LOCALHOST with ROS_STATIC_PEERS) and a test-unique ROS_DOMAIN_ID; the test process itself
is outside both and judges only from what the processes report and what the recorder wrote.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / 'demo'))
sys.path.insert(0, str(HERE))

import analysis  # noqa: E402
import multihost_netns  # noqa: E402
import scenarios  # noqa: E402
from bagdata import load_run  # noqa: E402
from ros_harness import NodeProcess, find_executable, pick_domain_id, ros_env  # noqa: E402

from exo_msgs_py.dds import PROFILE_ENV  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.ros, pytest.mark.slow]

PUBSUB = HERE / 'multihost_pubsub.py'
TRIGGER = HERE / 'multihost_trigger.py'
COUNT = 120
FAST_DDS_DEFAULTS = ('<?xml version="1.0" encoding="UTF-8" ?>\n'
                     '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
                     '  <participant profile_name="fast_dds_defaults"><rtps/></participant>\n'
                     '</profiles>\n')


@pytest.fixture(scope='module')
def hosts():
    """Two namespaces for this module, deleted afterwards whatever the tests did."""
    reason = multihost_netns.unavailable()
    if reason:
        pytest.skip(f'multi-host tests need two network namespaces: {reason}')
    try:
        pair = multihost_netns.HostPair.create()
    except RuntimeError as err:
        pytest.skip(f'multi-host tests need two network namespaces, and making them failed: {err}')
    try:
        yield pair
    finally:
        pair.destroy()


class Processes:
    """Processes started inside the namespaces; all stopped at the end of the test."""

    def __init__(self, log_dir: Path, domain_id: int) -> None:
        self.log_dir = log_dir
        self.domain_id = domain_id
        self.started: list = []

    def env(self, discovery: str = 'SUBNET', profile: Optional[Path] = None,
            peers: str = '') -> dict:
        """A suite process's environment across hosts; `profile` makes a non-suite process."""
        env = ros_env(self.domain_id)
        for name in (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_LOCALHOST_ONLY',
                     'ROS_STATIC_PEERS'):
            env.pop(name, None)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
        if peers:
            env['ROS_STATIC_PEERS'] = peers
        if profile is not None:
            env[PROFILE_ENV] = str(profile)
        return env

    def start(self, host: multihost_netns.Host, name: str, argv: list,
              env: Optional[dict] = None) -> NodeProcess:
        proc = NodeProcess(name, host.argv(argv), env or self.env(), self.log_dir / f'{name}.log')
        self.started.append(proc)
        return proc

    def start_node(self, host: multihost_netns.Host, node: str, params: dict) -> NodeProcess:
        """An installed node executable with its parameters from a params file, as ros2 run."""
        pfile = self.log_dir / f'{node}_params.yaml'
        pfile.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
        exe = find_executable(scenarios.NODE_PACKAGES[node], node)
        return self.start(host, node, [exe, '--ros-args', '--params-file', pfile,
                                       '-r', f'__node:={node}'])

    def stop_all(self) -> None:
        for proc in self.started:
            proc.stop(10.0)

    def logs(self) -> str:
        return '\n'.join(f'===== {p.name} exit={p.returncode}\n{p.log()[-4000:]}'
                         for p in self.started)


@pytest.fixture
def procs(tmp_path, hosts):
    p = Processes(tmp_path, pick_domain_id())
    try:
        yield p
    finally:
        p.stop_all()


def _wait(condition: Callable[[], object], timeout_s: float, what: str, procs: Processes,
          watch: tuple = ()) -> object:
    """Poll `condition` until truthy; fail naming `what` (with the logs) at the deadline or
    when a process of `watch` ended first."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        dead = [p for p in watch if p.returncode is not None]
        if dead or time.monotonic() > deadline:
            why = (f'{dead[0].name} exited {dead[0].returncode}' if dead
                   else f'{timeout_s:g} s passed')
            raise AssertionError(f'{why} while waiting for {what}:\n{procs.logs()}')
        time.sleep(0.05)


def _line(proc: NodeProcess, prefix: str) -> Optional[str]:
    return next((ln for ln in proc.log().splitlines() if ln.startswith(prefix)), None)


def _shm_maps(pid: int) -> set:
    """Fast DDS shared-memory files a process has mapped: segments and listening ports."""
    lines = Path(f'/proc/{pid}/maps').read_text().splitlines()
    return {ln.split()[-1].split('/')[-1] for ln in lines if '/dev/shm/fastrtps_' in ln}


def _pub_to_sub(procs: Processes, hosts, tmp_path: Path, pub_env: dict, sub_env: dict):
    """COUNT reliable messages from the exo host to the workstation: (sent, received, the
    subscriber's shared-memory mappings once it was ready)."""
    go = tmp_path / 'go'
    sub = procs.start(hosts.ws, 'subscriber', [sys.executable, PUBSUB, 'sub', '--count', COUNT],
                      sub_env)
    pub = procs.start(hosts.exo, 'publisher', [sys.executable, PUBSUB, 'pub', '--count', COUNT,
                                               '--go', go], pub_env)
    _wait(lambda: _line(sub, 'READY'), 60.0, 'the subscriber to start', procs, (sub,))
    shm = _shm_maps(sub.proc.pid)
    _wait(lambda: _line(sub, 'MATCHED'), 60.0, 'the subscriber to discover the publisher',
          procs, (sub, pub))
    go.touch()
    _wait(lambda: sub.returncode is not None and pub.returncode is not None, 90.0,
          'both ends to finish', procs)
    sent, received = _line(pub, 'SENT'), _line(sub, 'RECEIVED')
    assert sent and received, procs.logs()
    return int(sent.split()[1]), int(received.split()[1]), shm


@pytest.mark.parametrize('publisher, subscriber', [('plain', 'plain'), ('suite', 'plain'),
                                                   ('plain', 'suite'), ('suite', 'suite')])
def test_data_flows_across_hosts_between_suite_and_plain_processes(procs, hosts, tmp_path,
                                                                   publisher, subscriber):
    """The issue's table: before the interfaces profile, plain -> suite delivered 0 of 120."""
    plain = tmp_path / 'fast_dds_defaults.xml'
    plain.write_text(FAST_DDS_DEFAULTS)
    envs = {role: procs.env(profile=plain if kind == 'plain' else None)
            for role, kind in (('pub', publisher), ('sub', subscriber))}
    sent, received, shm = _pub_to_sub(procs, hosts, tmp_path, envs['pub'], envs['sub'])
    print(f'{publisher} publisher -> {subscriber} subscriber across hosts: {received} of {sent}')
    assert sent == COUNT
    assert received == COUNT, procs.logs()
    if subscriber == 'suite':
        assert shm == set(), f'a suite process under SUBNET mapped shared memory: {shm}'
        assert 'no shared memory' in procs.started[0].log()


def test_static_peers_carry_data_without_multicast_discovery(procs, hosts, tmp_path):
    """LOCALHOST with ROS_STATIC_PEERS: rmw_fastrtps adds its shared-memory transport, the
    suite's profile still opens no shared-memory port (no SHM locator announced)."""
    envs = {'pub': procs.env('LOCALHOST', peers=hosts.ws.address),
            'sub': procs.env('LOCALHOST', peers=hosts.exo.address)}
    sent, received, shm = _pub_to_sub(procs, hosts, tmp_path, envs['pub'], envs['sub'])
    print(f'suite -> suite, LOCALHOST with static peers: {received} of {sent}; '
          f'subscriber maps {sorted(shm)}')
    assert (sent, received) == (COUNT, COUNT), procs.logs()
    assert not any(name.startswith('fastrtps_port') for name in shm), shm


def test_paper001_reach_with_the_bridge_on_another_host(procs, hosts, tmp_path):
    """The paper 001 VSDH reach end to end: bridge on the exo host; controller, recorder and
    the operator on the workstation. Judged from the workstation's bag."""
    sc = next(s for s in scenarios.scenarios(short=True) if s.name == 'paper001_vsdh_constraint')
    bag = tmp_path / 'bag'
    procs.start_node(hosts.exo, 'hardware_bridge',
                     scenarios.flatten_params(sc.params('hardware_bridge')))
    procs.start_node(hosts.ws, 'joint_controller',
                     scenarios.flatten_params(sc.params('joint_controller')))
    recorder = procs.start(hosts.ws, 'bag_record',
                           [find_executable('exo_msgs_py', 'bag_record'), '-o', bag, *sc.record])
    trigger = procs.start(hosts.ws, 'multihost_trigger',
                          [sys.executable, TRIGGER, '--goal', *sc.goal_point,
                           '--motion-s', sc.motion_s, '--record', *sc.record])
    _wait(lambda: trigger.returncode is not None, 150.0, 'the operator to finish the reach',
          procs, tuple(p for p in procs.started if p is not trigger))
    assert trigger.returncode == 0, procs.logs()
    assert recorder.stop(20.0) == 0, procs.logs()

    with Reader(bag) as reader:          # metadata and index agree with the messages
        indexed = reader.message_count
        read = sum(1 for _ in reader.messages())
    run = load_run(bag)
    assert indexed == read == sum(run.counts.values()) > 0, (indexed, read, run.counts)
    states = run.joint('joint_states')
    bridge = [d['values'] for d in run.diagnostics
              if d['name'].startswith('hardware_bridge') and 'accepted' in d['values']]
    # every joint_command the bridge took, before enable (ignored) and after (accepted)
    taken = max((sum(int(v.get(k, 0)) for k in ('accepted', 'ignored_not_enabled', 'rejected'))
                 for v in bridge), default=0)
    age_ms = (states.t_s + run.start_ns * 1e-9 - states.stamp_s) * 1e3
    v = analysis.reach(run, 'rehab4', scenarios.X_D_001).values
    print(f'across hosts: {run.counts}; the bridge took {taken} joint_command; '
          f'joint_states age at the workstation median {np.median(age_ms):.2f} ms, '
          f'p99 {np.percentile(age_ms, 99):.2f} ms; bridge-side command age median '
          f'{bridge[-1].get("age_median_ms") if bridge else "?"} ms; reach {v}')
    # the bridge's state stream crossed to the workstation, in order
    assert run.counts.get('joint_states', 0) > 100, run.counts
    assert np.all(np.diff(states.stamp_s) > 0), 'joint_states out of order or repeated'
    # the controller's commands crossed to the bridge: it counted them and the arm followed
    assert run.counts.get('joint_command', 0) > 100, run.counts
    assert taken > 100, f'the bridge reports {taken} commands taken: {bridge[-1:]}'
    assert v['final_error_mm'] < 5.0, v
