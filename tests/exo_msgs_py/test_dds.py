"""The suite's Fast DDS set-up: when the UDP user-data profile is chosen, and what it says."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from exo_msgs_py.dds import PROFILE_ENV, PROFILE_PATH, configure_environment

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


def test_the_profile_is_a_default_participant_profile_on_udp_loopback():
    root = ET.parse(PROFILE_PATH).getroot()
    participants = root.findall('f:participant', NS)
    assert len(participants) == 1
    assert participants[0].get('is_default_profile') == 'true'
    locators = participants[0].findall('f:rtps/f:defaultUnicastLocatorList/f:locator', NS)
    assert [loc.findtext('f:udpv4/f:address', namespaces=NS) for loc in locators] == ['127.0.0.1']
    assert not participants[0].findall('.//f:shm', NS)
