"""BagWriter: flush policy by time and by size, rosbag2 metadata, typed errors."""
from __future__ import annotations

import time

import pytest
import yaml
from bag_helpers import joint_state_bytes, read_seqs
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

from exo_msgs_py.bag import (BagError, BagExistsError, BagWriter, TopicNotFoundError,
                             UnknownTypeError, bag_info, read_messages)
from exo_msgs_py.bag.types import message_class
from exo_msgs_py.errors import ExoError

INF = QosTime(9223372036, 854775807)
RELIABLE = Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               INF, INF, QosLiveliness.AUTOMATIC, INF, False)


def test_flushes_after_the_interval_and_after_the_size_bound(tmp_path):
    w = BagWriter(tmp_path / 't', 'mcap', flush_interval_s=0.05, flush_bytes=10**9)
    conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    w.write(conn, 1, joint_state_bytes(0, 0))
    w.write(conn, 2, joint_state_bytes(1, 0))
    assert w.flush_count == 0
    time.sleep(0.06)
    w.maybe_flush()
    assert w.flush_count == 1
    w.close()
    s = BagWriter(tmp_path / 's', 'sqlite3', flush_interval_s=3600.0, flush_bytes=1000)
    conn = s.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    size = len(joint_state_bytes(0, 0))
    for k in range(3 * 1000 // size + 3):
        s.write(conn, k, joint_state_bytes(k, 0))
    assert s.flush_count >= 3
    s.close()
    s.close()  # idempotent


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_is_rosbag2_version_9_with_qos_and_hash(tmp_path, storage):
    with BagWriter(tmp_path / 'b', storage) as w:
        conn = w.add_topic('/robot_description', 'std_msgs/msg/String', [RELIABLE])
        w.write(conn, 5, b'\x00\x01\x00\x00\x04\x00\x00\x00abc\x00')
    meta = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['serialization_format'] == 'cdr'
    assert topic['type_description_hash'].startswith('RIHS01_')
    q = topic['offered_qos_profiles'][0]
    assert (q['reliability'], q['durability'], q['history']) == ('reliable', 'transient_local',
                                                                 'unknown')
    assert q['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert isinstance(info['custom_data'], dict)
    assert bag_info(tmp_path / 'b').topic('/robot_description').offered_qos_profiles == (RELIABLE,)


def test_typed_errors_for_unknown_types_existing_bags_and_missing_topics(tmp_path):
    with pytest.raises(UnknownTypeError, match='foo_msgs/msg/Bar'):
        message_class('foo_msgs/msg/Bar')
    with pytest.raises(UnknownTypeError, match='pkg/msg/Name'):
        message_class('JointState')
    w = BagWriter(tmp_path / 'b', 'mcap')
    with pytest.raises(UnknownTypeError) as err:
        w.add_topic('/x', 'foo_msgs/msg/Bar')
    assert isinstance(err.value, ExoError)
    conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    w.write(conn, 1, joint_state_bytes(0, 0))
    w.close()
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / 'b')
    with pytest.raises(BagError, match='storage'):
        BagWriter(tmp_path / 'c', 'rosbag1')
    with pytest.raises(TopicNotFoundError, match='/nope'):
        list(read_messages(tmp_path / 'b', ['/nope']))
    with pytest.raises(TopicNotFoundError, match='/nope'):
        bag_info(tmp_path / 'b').topic('/nope')
    assert [s for s, _, _ in read_seqs(tmp_path / 'b')] == [0]
