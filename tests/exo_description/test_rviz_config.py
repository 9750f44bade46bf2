"""The rviz config: base_link fixed, the arm from robot_description (+ /tf) and the suite's
markers, on the topics and QoS the suite publishes them with."""
from pathlib import Path

import yaml

from exo_msgs_py import topics

RVIZ = Path(__file__).resolve().parents[2] / 'exo_description' / 'rviz' / 'exo.rviz'


def test_rviz_config_shows_the_arm_from_the_suites_topics():
    doc = yaml.safe_load(RVIZ.read_text())
    manager = doc['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'base_link'
    displays = {d['Class']: d for d in manager['Displays']}
    model = displays['rviz_default_plugins/RobotModel']
    assert model['Description Source'] == 'Topic'
    assert model['Description Topic']['Value'] == '/' + topics.ROBOT_DESCRIPTION
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
    assert 'rviz_default_plugins/TF' in displays
    markers = displays['rviz_default_plugins/MarkerArray']
    assert markers['Topic']['Value'] == '/' + topics.MARKERS
    assert markers['Topic']['Reliability Policy'] == 'Reliable'


def test_the_rviz_config_is_installed_with_the_package():
    setup = (RVIZ.parents[1] / 'setup.py').read_text()
    assert "_tree('rviz')" in setup
