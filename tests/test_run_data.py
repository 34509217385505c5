"""What a run's messages are read into: each topic by its absolute name, the rest ignored."""

import struct

import pytest

from mp_bringup.run_data import run_from_messages
from mp_msgs_py import conversions as cv
from mp_msgs_py.domain import Detection, TargetState, UnicycleState

ODOM = cv.odometry_from_state(UnicycleState(1.0, 2.0, 0.5, 0.3, 0.1), 1.5, 'pursuer_1/base_link')
TRUTH = cv.target_to_msg(TargetState(4, 1.5, 3.0, 4.0, 0.1, 0.0))
DET = cv.detection_to_msg(Detection(1.5, 2, 3.1, 4.1, (0.01, 0.0, 0.0, 0.01)))
PLAN = cv.path_to_msg(1.5, [(0.0, 0.0), (1.0, 1.0)])


def test_each_topic_is_read_by_its_absolute_name():
    items = [('/clock', 0, cv.clock_msg(1.5)),
             ('/pursuer_1/odom', 0, ODOM), ('/pursuer_1/odom', 0, ODOM),
             ('/pursuer_2/detections', 0, DET),
             ('/ground_truth/targets', 0, TRUTH),
             # Not the run's data: another leaf of a pursuer, a relative or prefixed name,
             # a pursuer topic whose leaf is not read (its index is not parsed).
             ('/pursuer_1/plan', 0, PLAN), ('ground_truth/targets', 0, TRUTH),
             ('xground_truth/targets', 0, TRUTH), ('/pursuer_x/plan', 0, PLAN),
             ('/pursuers/odom', 0, ODOM), ('/clock2', 0, cv.clock_msg(9.0))]
    run = run_from_messages(items)
    assert list(run.pursuers) == [1]
    assert run.pursuers[1].tolist() == [[1.5, 1.0, 2.0, cv.quaternion_to_yaw(
        cv.yaw_to_quaternion(0.5)), 0.3, 0.1]] * 2
    assert run.detections.tolist() == [[1.5, 2.0, 3.1, 4.1]]
    assert list(run.targets) == [4] and run.targets[4].tolist() == [[1.5, 3.0, 4.0, 0.1, 0.0]]
    assert run.end_time == 1.5


def test_a_read_pursuer_topic_with_a_malformed_index_is_an_error():
    with pytest.raises(ValueError):
        run_from_messages([('/pursuer_x/odom', 0, ODOM)])


def test_a_bag_is_read_as_its_messages_are_though_only_the_topics_held_are_decoded(tmp_path,
                                                                                   monkeypatch):
    from rclpy.serialization import serialize_message

    from mp_bringup.bag import BagWriter, messages
    from mp_bringup.run_data import load_run
    items = [('/clock', cv.clock_msg(1.5)), ('/pursuer_1/odom', ODOM),
             ('/pursuer_1/plan', PLAN), ('/ground_truth/targets', TRUTH),
             ('/pursuer_2/detections', DET), ('/clock', cv.clock_msg(2.0))]
    types = {'/clock': 'rosgraph_msgs/msg/Clock', '/pursuer_1/odom': 'nav_msgs/msg/Odometry',
             '/pursuer_1/plan': 'nav_msgs/msg/Path',
             '/ground_truth/targets': 'nav_msgs/msg/Odometry',
             '/pursuer_2/detections': 'geometry_msgs/msg/PoseWithCovarianceStamped'}
    writer = BagWriter(tmp_path / 'bag')
    for topic, msgtype in types.items():
        writer.add_topic(topic, msgtype)
    for k, (topic, msg) in enumerate(items):
        writer.write(topic, k, serialize_message(msg))
    writer.close()
    every = list(messages(tmp_path / 'bag'))
    assert [t for t, _, _ in every] == [t for t, _ in items]
    assert [t for t, _, _ in messages(tmp_path / 'bag', select=lambda t: 'pursuer' in t)] == \
        ['/pursuer_1/odom', '/pursuer_1/plan', '/pursuer_2/detections']
    assert list(messages(tmp_path / 'bag', select=lambda t: False)) == []
    # The plan is not decoded at all; the run's data is what reading every message gives.
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore
    decoded, parsed = [], []
    deserialize = Typestore.deserialize_cdr
    monkeypatch.setattr(Typestore, 'deserialize_cdr', lambda self, raw, msgtype: (
        decoded.append(msgtype), deserialize(self, raw, msgtype))[1])
    monkeypatch.setattr('mp_bringup.bag.get_types_from_msg', lambda text, name: (
        parsed.append(name), get_types_from_msg(text, name))[1])
    run, want = load_run(tmp_path / 'bag'), run_from_messages(every)
    assert 'nav_msgs/msg/Path' not in decoded and len(decoded) == len(items) - 1
    # Nor its definition parsed, and each one read parsed once (two odometry topics here).
    assert parsed.count('nav_msgs/msg/Odometry') == 1 and 'nav_msgs/msg/Path' not in parsed
    assert run.pursuers[1].tolist() == want.pursuers[1].tolist()
    assert run.targets[4].tolist() == want.targets[4].tolist()
    assert run.detections.tolist() == want.detections.tolist()
    assert (run.captures, run.exits, run.collisions, run.confirmed, run.modes) == (
        want.captures, want.exits, want.collisions, want.confirmed, want.modes)
    assert run.end_time == want.end_time == 2.0


def _odometry_connection(msgdef, digest: str):
    from rosbags.interfaces import Connection, ConnectionExtRosbag2
    return Connection(1, '/pursuer_0/odom', 'nav_msgs/msg/Odometry', msgdef, digest, 1,
                      ConnectionExtRosbag2('cdr', []), None)


def test_a_type_no_definition_gives_is_read_as_jazzy_s():
    from rclpy.serialization import serialize_message
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    from mp_bringup.bag import type_store
    none = MessageDefinition(MessageDefinitionFormat.NONE, '')
    store = type_store([_odometry_connection(none, '')], 'bag')
    msg = store.deserialize_cdr(serialize_message(ODOM), 'nav_msgs/msg/Odometry')
    assert cv.state_from_odometry(msg) == cv.state_from_odometry(ODOM)


def test_a_definition_that_does_not_hash_to_its_connection_s_type_hash_is_refused(tmp_path):
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    from mp_bringup.bag import BagWriter, type_store
    writer = BagWriter(tmp_path / 'bag')  # what the recorder writes: its definition and hash
    writer.add_topic('/pursuer_0/odom', 'nav_msgs/msg/Odometry')
    writer.close()
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'bag') as reader:
        (conn,) = reader.connections
    assert conn.digest.startswith('RIHS01_') and type_store([conn], 'bag')
    # The same definition with one field renamed: another type under the same name.
    renamed = MessageDefinition(MessageDefinitionFormat.MSG,
                                conn.msgdef.data.replace('child_frame_id', 'child_frame'))
    assert renamed.data != conn.msgdef.data
    with pytest.raises(ValueError, match=r'bag: topic /pursuer_0/odom: its '
                       r'nav_msgs/msg/Odometry definition hashes to RIHS01_\w+, not its '
                       r'recorded RIHS01_'):
        type_store([_odometry_connection(renamed, conn.digest)], 'bag')


def test_two_types_of_the_same_text_are_both_read():
    """Two types with one text (as Twist and Accel, or a package's own): both are read."""
    from rosbags.interfaces import (
        Connection,
        ConnectionExtRosbag2,
        MessageDefinition,
        MessageDefinitionFormat,
    )

    from mp_bringup.bag import type_store
    text = MessageDefinition(MessageDefinitionFormat.MSG, 'float64 x\nfloat64 y\n')
    names = ('a_msgs/msg/P', 'a_msgs/msg/Q')  # in no store of rosbags': only the bag has them
    conns = [Connection(k, f'/t{k}', name, text, '', 1, ConnectionExtRosbag2('cdr', []), None)
             for k, name in enumerate(names)]
    store = type_store(conns, 'bag')
    raw = bytes([0, 1, 0, 0]) + struct.pack('<dd', 1.5, -2.0)  # little-endian CDR
    for name in names:
        msg = store.deserialize_cdr(raw, name)
        assert (msg.x, msg.y) == (1.5, -2.0)
