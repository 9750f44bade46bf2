"""joint_state_cdr packs the same bytes as rosbags' serializer and validates as before."""
import numpy as np
import pytest

from exo_msgs_py.bag.types import joint_state_cdr, typestore
from exo_msgs_py.errors import MessageError


def _rosbags_cdr(names, position, velocity, effort, stamp_ns, frame_id):
    store = typestore()
    T = store.types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    empty = np.empty(0)
    msg = T['sensor_msgs/msg/JointState'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nanosec), frame_id=frame_id),
        name=list(names),
        **{f: empty if v is None else np.asarray(v, dtype=np.float64)
           for f, v in (('position', position), ('velocity', velocity), ('effort', effort))})
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def test_bytes_equal_rosbags_on_random_messages():
    rng = np.random.default_rng(41)
    letters = list('abcdefghij_') + ['\u00e9', '\u03c9']
    for _ in range(3000):
        n = int(rng.integers(1, 8))
        names = tuple(''.join(rng.choice(letters, size=int(rng.integers(1, 12))))
                      + str(i) for i in range(n))
        frame_id = ''.join(rng.choice(letters, size=int(rng.integers(0, 9))))
        fields = [None if rng.random() < 0.3 else rng.normal(size=n) * 10.0 ** rng.integers(-3, 4)
                  for _ in range(3)]
        stamp_ns = int(rng.integers(0, 2 ** 31 * 10 ** 9)) if rng.random() < 0.9 else 0
        got = joint_state_cdr(names, *fields, stamp_ns=stamp_ns, frame_id=frame_id)
        assert got == _rosbags_cdr(names, *fields, stamp_ns, frame_id)
        back = typestore().deserialize_cdr(got, 'sensor_msgs/msg/JointState')
        assert back.name == list(names) and back.header.frame_id == frame_id
        for f, v in zip(('position', 'velocity', 'effort'), fields):
            np.testing.assert_array_equal(getattr(back, f), np.empty(0) if v is None else v)


def test_a_list_of_names_and_lists_of_values_are_taken():
    got = joint_state_cdr(['a', 'b'], [1, 2], None, (0.5, -0.5), stamp_ns=3)
    assert got == _rosbags_cdr(('a', 'b'), [1.0, 2.0], None, [0.5, -0.5], 3, '')


@pytest.mark.parametrize('names, values, field', [
    ((), None, 'name'), (('a', 'a'), None, 'name[1]'), (('a', 'b'), [1.0], 'position'),
    (('a', 'b'), [1.0, float('nan')], 'position[1]'), (('a', 3), None, 'name'),
    ([['a'], 'b'], None, 'name')])
def test_invalid_commands_raise_message_error(names, values, field):
    with pytest.raises(MessageError) as err:
        joint_state_cdr(names, values)
    assert err.value.field == field


def _full_path(data, names):
    from exo_msgs_py.conversions import joint_state_to_arrays
    try:
        return joint_state_to_arrays(typestore().deserialize_cdr(data, 'sensor_msgs/msg/JointState'),
                                     names)
    except Exception as err:  # noqa: BLE001 - the outcome compared is "rejected"
        return err


def test_fast_decode_equals_rosbags_plus_conversion_or_defers_to_it():
    """On valid, reordered, partial and byte-mutated messages the fast path returns exactly what
    the full path returns, or None (then the full path decides, errors included)."""
    from exo_msgs_py.bag.types import joint_state_arrays_from_cdr
    rng = np.random.default_rng(42)
    expected = ('shoulder_flexion', 'shoulder_abduction', 'shoulder_rotation', 'elbow_flexion')
    fast = 0
    for k in range(4000):
        names = list(expected)
        if k % 10 == 1:
            rng.shuffle(names)
        fields = [rng.normal(size=4) if rng.random() < 0.7 else None for _ in range(3)]
        if k % 13 == 2:
            fields[1] = np.array([1.0, np.inf, 0.0, 0.0])
        data = bytearray(_rosbags_cdr(names, *fields, int(rng.integers(0, 2 ** 60)),
                                      'base_link' * int(rng.integers(0, 2))))
        if k % 3 == 0:
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        if k % 17 == 0:
            data += b'\0' * int(rng.integers(1, 9))
        data = bytes(data)
        got = joint_state_arrays_from_cdr(data, expected)
        ref = _full_path(data, expected)
        if got is None:
            continue
        fast += 1
        assert not isinstance(ref, Exception), (k, ref)
        assert got.names == ref.names and got.stamp_ns == ref.stamp_ns
        for f in ('position', 'velocity', 'effort'):
            a, b = getattr(got, f), getattr(ref, f)
            assert (a is None) == (b is None)
            if a is not None:
                assert a.dtype == b.dtype and a.flags.writeable
                np.testing.assert_array_equal(a, b)
    assert fast > 1500


def test_values_whose_sum_overflows_are_packed_and_read_like_any_finite_values():
    """The finiteness tests work on the sum; huge finite values (a sum of inf) take the
    per-entry test and are accepted, a NaN beside them is still rejected."""
    from exo_msgs_py.bag.types import joint_state_arrays_from_cdr
    names = ('a', 'b', 'c')
    big = [1e308, 1e308, -5e-324]
    data = joint_state_cdr(names, big, [-1e308, -1e308, 0.0], None, stamp_ns=7)
    assert data == _rosbags_cdr(names, big, [-1e308, -1e308, 0.0], None, 7, '')
    got = joint_state_arrays_from_cdr(data, names)
    ref = _full_path(data, names)
    assert got is None or got.position.tolist() == ref.position.tolist()
    assert ref.position.tolist() == big
    with pytest.raises(MessageError) as err:
        joint_state_cdr(names, [1e308, 1e308, float('nan')])
    assert err.value.field == 'position[2]'


def test_every_set_of_given_fields_and_frame_length_packs_like_rosbags():
    """The whole message is one struct per (names, frame id, given fields): each of the 8 sets
    of fields on both alignments of the value blocks (frame ids of 0-8 characters)."""
    for n in (1, 2, 4, 6):
        names = tuple(f'joint_{i}' for i in range(n))
        for given in range(8):
            fields = [np.arange(n) * 0.5 - 1.0 if given & bit else None for bit in (1, 2, 4)]
            for length in range(9):
                frame_id = 'f' * length
                assert (joint_state_cdr(names, *fields, stamp_ns=12_345_678_901, frame_id=frame_id)
                        == _rosbags_cdr(names, *fields, 12_345_678_901, frame_id))


def test_names_and_frame_ids_of_other_types_are_rejected_as_before():
    with pytest.raises(MessageError) as err:
        joint_state_cdr([['a'], 'b'], [1.0, 2.0])
    assert err.value.field == 'name'
    with pytest.raises(AttributeError):
        joint_state_cdr(('a',), [1.0], frame_id=b'base')
    with pytest.raises(MessageError):
        joint_state_cdr(('a', 'a'), [1.0, 2.0], frame_id=3)
    assert joint_state_cdr(['a', 'b'], [1.0, 2.0]) == joint_state_cdr(('a', 'b'), [1.0, 2.0])
