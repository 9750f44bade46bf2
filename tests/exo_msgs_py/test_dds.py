"""The suite's Fast DDS set-up: when the UDP user-data profile is chosen, what it says, and
that processes on Fast DDS's defaults still talk with the suite."""
from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from bag_helpers import read_seqs, start_publisher, stop_publisher, wait_for_text

from exo_msgs_py.dds import PROFILE_ENV, PROFILE_PATH, configure_environment

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_profile_is_set_for_fast_dds_when_the_user_chose_none(tmp_path):
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(PROFILE_PATH)
    env = {}                                   # Fast DDS is Jazzy's default RMW
    assert configure_environment(env, cwd=tmp_path)
    assert env[PROFILE_ENV] == str(PROFILE_PATH)


def test_a_profile_the_user_chose_is_kept(tmp_path):
    for name in (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env = {name: '/etc/my_profile.xml'}
        assert not configure_environment(env, cwd=tmp_path)
        assert env == {name: '/etc/my_profile.xml'}
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    env = {}
    assert not configure_environment(env, cwd=tmp_path)
    assert env == {}


def test_other_rmw_implementations_are_left_alone(tmp_path):
    env = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert not configure_environment(env, cwd=tmp_path)
    assert PROFILE_ENV not in env


def test_a_missing_packaged_profile_leaves_fast_dds_on_its_defaults(tmp_path, monkeypatch):
    import exo_msgs_py.dds as dds
    monkeypatch.setattr(dds, 'PROFILE_PATH', tmp_path / 'not_installed.xml')
    env = {}
    assert not dds.configure_environment(env, cwd=tmp_path)
    assert env == {}


def test_the_profile_is_a_default_participant_profile_on_udp_loopback():
    root = ET.parse(PROFILE_PATH).getroot()
    participants = root.findall('f:participant', NS)
    assert len(participants) == 1
    assert participants[0].get('is_default_profile') == 'true'
    locators = participants[0].findall('f:rtps/f:defaultUnicastLocatorList/f:locator', NS)
    assert [loc.findtext('f:udpv4/f:address', namespaces=NS) for loc in locators] == ['127.0.0.1']
    assert not participants[0].findall('.//f:shm', NS)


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
