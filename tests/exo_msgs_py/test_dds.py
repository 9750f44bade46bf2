"""The suite's Fast DDS set-up: which packaged profile fits which discovery range, what the
profiles say, and that processes on Fast DDS's defaults still talk with the suite.

Across hosts (two network namespaces) the same set-up is tested in tests/e2e/test_multihost.py.
"""
from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from bag_helpers import read_seqs, start_publisher, stop_publisher, wait_for_text

from exo_msgs_py.dds import (INTERFACES_PROFILE_PATH, PROFILE_ENV, PROFILE_PATH,
                             configure_environment, describe, discovery_range, profile_for,
                             static_peers)

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
LOCALHOST = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_profile_is_set_for_fast_dds_when_the_user_chose_none(tmp_path):
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp', **LOCALHOST}
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(PROFILE_PATH)
    env = dict(LOCALHOST)                      # Fast DDS is Jazzy's default RMW
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(PROFILE_PATH)


@pytest.mark.parametrize('env, expected', [
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, PROFILE_PATH),
    ({'ROS_LOCALHOST_ONLY': '1', 'ROS_STATIC_PEERS': '10.0.0.2'}, PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'NEARBY'}, PROFILE_PATH),   # rcl: unknown is LOCALHOST
    ({}, INTERFACES_PROFILE_PATH),                                  # rcl: unset is SUBNET
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': ''}, INTERFACES_PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, INTERFACES_PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, INTERFACES_PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': 'exo-pc;10.0.0.2'},
     INTERFACES_PROFILE_PATH),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': ' ; '}, PROFILE_PATH),
])
def test_the_profile_fits_the_discovery_range_and_static_peers(tmp_path, env, expected):
    assert profile_for(env) == expected
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(expected)


def test_range_and_peers_are_read_as_rcl_reads_them():
    assert discovery_range({}) == 'SUBNET'
    assert discovery_range({'ROS_LOCALHOST_ONLY': '1', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}) \
        == 'LOCALHOST'
    assert discovery_range({'ROS_LOCALHOST_ONLY': '0', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}) \
        == 'OFF'
    assert static_peers({'ROS_STATIC_PEERS': 'a;;b; c '}) == ['a', 'b', 'c']
    assert static_peers({'ROS_STATIC_PEERS': 'a', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}) == []
    assert static_peers({'ROS_STATIC_PEERS': 'a', 'ROS_LOCALHOST_ONLY': '1'}) == []


def test_a_packaged_profile_in_the_variable_is_chosen_again_for_the_range(tmp_path):
    """A shell that exported the loopback profile for rviz keeps no SUBNET node on loopback."""
    env = {PROFILE_ENV: str(PROFILE_PATH), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(INTERFACES_PROFILE_PATH)
    env = {PROFILE_ENV: str(INTERFACES_PROFILE_PATH), **LOCALHOST}
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(PROFILE_PATH)


def test_a_profile_the_user_chose_is_kept(tmp_path):
    for name in (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env = {name: '/etc/my_profile.xml'}
        assert not configure_environment(env, cwd=tmp_path)
        assert env == {name: '/etc/my_profile.xml'}
        assert '/etc/my_profile.xml' in describe(env, cwd=tmp_path)
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    env = {}
    assert not configure_environment(env, cwd=tmp_path)
    assert env == {}


def test_other_rmw_implementations_are_left_alone(tmp_path):
    env = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert not configure_environment(env, cwd=tmp_path)
    assert PROFILE_ENV not in env
    assert describe(env, cwd=tmp_path).startswith('DDS: rmw_cyclonedds_cpp;')


def test_a_missing_packaged_profile_leaves_fast_dds_on_its_defaults(tmp_path, monkeypatch):
    import exo_msgs_py.dds as dds
    monkeypatch.setattr(dds, 'PROFILE_PATH', tmp_path / 'not_installed.xml')
    monkeypatch.setattr(dds, 'INTERFACES_PROFILE_PATH', tmp_path / 'not_installed_either.xml')
    for env in ({}, dict(LOCALHOST)):
        before = dict(env)
        assert not dds.configure_environment(env, cwd=tmp_path)
        assert env == before
        assert 'missing' in dds.describe(env, cwd=tmp_path)


def test_the_start_up_line_says_where_user_data_goes(tmp_path):
    env = dict(LOCALHOST)
    configure_environment(env, cwd=tmp_path)
    line = describe(env, cwd=tmp_path)
    assert 'discovery LOCALHOST' in line and 'UDPv4 loopback' in line and str(PROFILE_PATH) in line
    env = {'ROS_STATIC_PEERS': '10.0.0.2'}
    configure_environment(env, cwd=tmp_path)
    line = describe(env, cwd=tmp_path)
    assert 'discovery SUBNET, static peers 10.0.0.2' in line and 'no shared memory' in line
    assert '\n' not in line


def _participant(path: Path):
    root = ET.parse(path).getroot()
    participants = root.findall('f:participant', NS)
    assert len(participants) == 1
    assert participants[0].get('is_default_profile') == 'true'
    assert not root.findall('.//f:shm', NS) and 'SHM' not in path.read_text()
    return root, participants[0]


def test_the_profile_is_a_default_participant_profile_on_udp_loopback():
    _, participant = _participant(PROFILE_PATH)
    locators = participant.findall('f:rtps/f:defaultUnicastLocatorList/f:locator', NS)
    assert [loc.findtext('f:udpv4/f:address', namespaces=NS) for loc in locators] == ['127.0.0.1']


def test_the_interfaces_profile_has_one_udpv4_transport_and_no_builtin_ones():
    """No shared-memory transport where the profile decides (SUBNET), and no shared-memory
    locator where rmw_fastrtps adds that transport itself (LOCALHOST with static peers)."""
    root, participant = _participant(INTERFACES_PROFILE_PATH)
    kinds = {d.findtext('f:transport_id', namespaces=NS): d.findtext('f:type', namespaces=NS)
             for d in root.findall('f:transport_descriptors/f:transport_descriptor', NS)}
    used = [t.text for t in participant.findall('f:rtps/f:userTransports/f:transport_id', NS)]
    assert [kinds[t] for t in used] == ['UDPv4']
    assert participant.findtext('f:rtps/f:useBuiltinTransports', namespaces=NS) == 'false'
    locators = participant.findall('f:rtps/f:defaultUnicastLocatorList/f:locator', NS)
    assert len(locators) == 1 and locators[0].find('f:udpv4', NS) is not None
    assert not locators[0].findtext('f:udpv4/f:address', default='', namespaces=NS)


@pytest.mark.parametrize('path', [PROFILE_PATH, INTERFACES_PROFILE_PATH], ids=['loopback',
                                                                            'interfaces'])
def test_reliable_writers_repair_a_lost_sample_within_100_ms(path):
    """A dropped plan is resent at the writer's next heartbeat: the default writer profile sets
    the period to 100 ms (Fast DDS: 3 s; benchmarks/bench_dds_repair.py measures both)."""
    root = ET.parse(path).getroot()
    writers = [w for w in root.findall('f:data_writer', NS) if w.get('is_default_profile') == 'true']
    assert len(writers) == 1
    period = writers[0].find('f:times/f:heartbeatPeriod', NS)
    seconds = int(period.findtext('f:sec', '0', NS)) + int(period.findtext('f:nanosec', '0', NS)) * 1e-9
    assert 0.0 < seconds <= 0.1


@pytest.mark.ros
@pytest.mark.parametrize('plain', ['publisher', 'recorder'])
def test_a_process_on_fast_dds_defaults_talks_with_suite_processes(ros, tmp_path, plain):
    """rviz or `ros2 topic echo` keep Fast DDS's own transports: data flows both ways anyway."""
    default_profile = tmp_path / 'fastdds_defaults.xml'
    default_profile.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n'
                               f'<profiles xmlns="{NS["f"]}"/>\n')
    plain_env = {PROFILE_ENV: str(default_profile)}
    bag = tmp_path / 'bag'
    rec = ros.start_argv('bag_record', [VENV_LIB / 'bag_record', 'joint_states', '-o', bag],
                         env=plain_env if plain == 'recorder' else None)
    wait_for_text(rec.log_path, 'Recording to', 30.0, rec.proc)
    pub_log = tmp_path / 'publisher.log'
    pub = start_publisher({**ros.env, **(plain_env if plain == 'publisher' else {})}, pub_log,
                          '--rate-hz', '200', '--seconds', '2')
    pub.wait(60.0)
    sent = stop_publisher(pub, pub_log)
    assert rec.stop(20.0) == 0, rec.log()
    assert sent > 300
    assert [seq for seq, _, _ in read_seqs(bag)] == list(range(sent))
