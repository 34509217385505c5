"""What the bag says of its topics: the publishers' offered QoS and the RIHS01 type hashes."""

from pathlib import Path
import subprocess

from conftest import spin_until
from mcap.reader import make_reader
import pytest
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.highlevel import AnyReader
from std_msgs.msg import Header
import yaml

from mp_bringup.bag import BagWriter, is_complete, messages, offered_qos
from mp_bringup.recorder_node import contract_profile, offered_profile, RecorderNode
from mp_msgs_py import qos

pytestmark = pytest.mark.ros

RCLPY_OWN = {'/rosout', '/parameter_events'}


def channel_metadata(bag: Path) -> dict[str, dict[str, str]]:
    """Return each topic's MCAP channel metadata, read with the mcap package."""
    out = {}
    for path in bag.glob('*.mcap'):
        with open(path, 'rb') as f:
            for channel in make_reader(f).get_summary().channels.values():
                out[channel.topic] = dict(channel.metadata)
    return out


def node_publishers(ctx, tmp_path: Path) -> list[tuple[str, str, QoSProfile]]:
    """Every publisher the Marco Polo nodes create: (node, topic, profile), from rclpy."""
    from mp_planner.planner_node import PlannerNode
    from mp_pursuit.pursuit_node import PursuitNode
    from mp_sim.sim_node import SimNode
    from mp_tracker.tracker_node import TrackerNode
    paper = [Parameter('scenario', value='paper')]
    nodes = [SimNode(context=ctx, parameter_overrides=paper),
             TrackerNode(context=ctx, parameter_overrides=paper),
             PlannerNode(context=ctx, parameter_overrides=paper),
             PursuitNode(context=ctx, namespace='pursuer_0', parameter_overrides=paper),
             RecorderNode(context=ctx, parameter_overrides=[
                 Parameter('output', value=str(tmp_path / 'bag'))])]
    try:
        return [(n.get_name(), p.topic_name, p.qos_profile) for n in nodes for p in n.publishers]
    finally:
        nodes[-1].close()
        for n in nodes:
            n.destroy_node()


def test_contract_table_is_what_the_nodes_publish_with(ros_context, tmp_path):
    """The recorder's table of depths (discovery does not carry them) against the real code."""
    pubs = node_publishers(ros_context, tmp_path)
    checked = set()
    for node, topic, profile in pubs:
        want = contract_profile(topic)
        if want is None:
            continue
        got = (profile.history, profile.depth, profile.reliability, profile.durability)
        assert got == (want.history, want.depth, want.reliability, want.durability), \
            (node, topic)
        checked.add(topic)
    own = {t for _, t, _ in pubs if t not in RCLPY_OWN}
    # Every topic is in the table (one missing would be recorded as 'unknown', depth 0).
    assert own <= checked, ("topics missing from mp_msgs_py/qos.py's contract "
                            f'table (_PER_PURSUER, _SYSTEM): {sorted(own - checked)}')
    assert {'/clock', '/markers/world', '/pursuer_0/cmd_vel', '/pursuer_0/odom',
            '/tracks/confirmed', '/sim/step_done', '/recorder/progress'} <= checked


@pytest.mark.parametrize('topic, expected', [
    ('/clock', qos.CLOCK), ('/pursuer_3/odom', qos.SENSOR_STREAM),
    ('/run1/pursuer_12/cmd_vel', qos.COMMAND), ('/markers/world', qos.LATCHED_STATE),
    ('/run1/tracks/confirmed', qos.SENSOR_STREAM), ('/pursuer_0/captures', qos.EVENTS),
    ('/pursuers/poses', qos.SENSOR_STREAM), ('/run1/pursuers/poses', qos.SENSOR_STREAM),
    ('/chatter', None), ('/pursuer_0/chatter', None), ('/xmarkers/world', None),
    ('/run1/clock', None)])
def test_contract_profile_matches_run_relative_names(topic, expected):
    assert contract_profile(topic) is expected


@pytest.mark.parametrize('name, expected', [
    ('pursuer_3/odom', qos.SENSOR_STREAM), ('pursuer_12/cmd_vel', qos.COMMAND),
    ('tracks/events', qos.SENSOR_STREAM), ('recorder/progress', qos.LOCKSTEP),
    ('run_1/tracks/events', None), ('run_1/pursuer_0/odom', None), ('/clock', None),
    ('clock', None), ('pursuer_0/odom/x', None), ('pursuer_x/odom', None), ('chatter', None)])
def test_run_profile_names_only_a_topic_of_the_run_itself(name, expected):
    # What a recording sim waits for the recorder on: its own run's topics, not another's.
    assert qos.run_profile(name) is expected


def discovered(reliability, durability, lifespan_ns=None) -> TopicEndpointInfo:
    """Return a publisher as discovery reports it: no history, depth 0."""
    profile = QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0, reliability=reliability,
                         durability=durability)
    if lifespan_ns is not None:
        profile.lifespan = Duration(nanoseconds=lifespan_ns)
    return TopicEndpointInfo(qos_profile=profile)


def test_offered_profile_takes_depth_only_from_an_agreeing_contract():
    latched = discovered(ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL, 10**10)
    q = offered_profile(latched, qos.LATCHED_STATE)
    assert (q.history.name, q.depth, q.reliability.name, q.durability.name) == (
        'KEEP_LAST', 1, 'RELIABLE', 'TRANSIENT_LOCAL')
    assert (q.lifespan.sec, q.lifespan.nsec) == (10, 0)  # as discovered
    # A publisher that is not what the contract says: only what discovery knows.
    other = discovered(ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    q = offered_profile(other, qos.SENSOR_STREAM)
    assert (q.history.name, q.depth, q.reliability.name) == ('UNKNOWN', 0, 'BEST_EFFORT')
    q = offered_profile(latched, None)
    assert (q.history.name, q.depth) == ('UNKNOWN', 0)


def test_bag_writes_qos_and_type_hash_like_rosbag2(tmp_path):
    bag = BagWriter(tmp_path / 'bag')
    rihs = bag.type_hash('std_msgs/msg/Header')
    profiles = [offered_qos('reliable', 'transient_local', 'keep_last', 1),
                offered_qos('best_effort', 'volatile', 'keep_all', 7, deadline_ns=1_500_000_000)]
    bag.add_topic('/a', 'std_msgs/msg/Header', profiles, type_hash=rihs)
    with pytest.raises(ValueError, match='type hash'):
        bag.add_topic('/b', 'std_msgs/msg/Header', profiles, type_hash='RIHS01_' + '0' * 64)
    bag.write('/a', 1, serialize_message(Header(frame_id='map')))
    bag.close()
    meta = yaml.safe_load((tmp_path / 'bag/metadata.yaml').read_text())
    (entry,) = meta['rosbag2_bagfile_information']['topics_with_message_count']
    topic = entry['topic_metadata']
    assert topic['type_description_hash'] == rihs
    want = [{'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
             'durability': 'transient_local'},
            {'history': 'keep_all', 'depth': 7, 'reliability': 'best_effort',
             'durability': 'volatile'}]
    assert [{k: p[k] for k in want[0]} for p in topic['offered_qos_profiles']] == want
    assert topic['offered_qos_profiles'][1]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert topic['offered_qos_profiles'][0]['deadline'] == {'sec': 9223372036,
                                                            'nsec': 854775807}  # infinite
    channel = channel_metadata(tmp_path / 'bag')['/a']
    assert channel['topic_type_hash'] == rihs
    assert yaml.safe_load(channel['offered_qos_profiles']) == topic['offered_qos_profiles']
    with AnyReader([tmp_path / 'bag']) as reader:  # rosbags still reads it
        (conn,) = reader.connections
        assert [q.depth for q in conn.ext.offered_qos_profiles] == [1, 7]
        (msg,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
        assert msg.frame_id == 'map'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_names_jazzy_as_its_distribution(tmp_path, storage):
    """As ``ros2 bag info`` reads it: metadata.yaml, and the copy the storage file holds."""
    bag = BagWriter(tmp_path / 'bag', storage)
    bag.add_topic('/a', 'std_msgs/msg/Header')
    bag.write('/a', 1, serialize_message(Header(frame_id='map')))
    bag.close()
    meta = yaml.safe_load((tmp_path / 'bag/metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['ros_distro'] == 'jazzy'
    if storage == 'mcap':
        with open(next((tmp_path / 'bag').glob('*.mcap')), 'rb') as f:
            (record,) = [m for m in make_reader(f).iter_metadata() if m.name == 'rosbag2']
        stored = yaml.safe_load(record.metadata['serialized_metadata'])
        assert stored['ros_distro'] == 'jazzy'
    else:
        import sqlite3
        with sqlite3.connect(next((tmp_path / 'bag').glob('*.db3'))) as db:
            assert db.execute('SELECT ros_distro FROM schema').fetchall() == [('jazzy',)]
            (text,), = db.execute('SELECT metadata FROM metadata').fetchall()
        assert yaml.safe_load(text)['ros_distro'] == 'jazzy'
    with AnyReader([tmp_path / 'bag']) as reader:  # rosbags still reads it
        assert [reader.deserialize(raw, c.msgtype).frame_id
                for c, _, raw in reader.messages()] == ['map']


def test_the_recorder_keeps_its_clock_for_the_recording(ros_context, tmp_path):
    """A bag's receive times in one clock: use_sim_time is not switched mid-recording."""
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')), Parameter('use_sim_time', value=True)])
    try:
        switched = recorder.set_parameters([Parameter('use_sim_time', value=False)])[0]
        assert not switched.successful and 'one clock' in switched.reason
        assert recorder.get_parameter('use_sim_time').value is True
        assert recorder.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
    finally:
        recorder.close()
        recorder.destroy_node()


def test_rosbags_hash_is_the_one_rclpy_reports(ros_context, tmp_path):
    """The bag's hashes come from rosbags' type store; the graph's from the rmw."""
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray
    node = Node('hashes', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    bag = BagWriter(tmp_path / 'bag')
    kinds = {'clock_t': Clock, 'odom_t': Odometry, 'pose_t': PoseWithCovarianceStamped,
             'markers_t': MarkerArray, 'header_t': Header}
    for topic, kind in kinds.items():
        node.create_publisher(kind, topic, 1)
    assert spin_until(executor, lambda: all(node.get_publishers_info_by_topic(f'/{t}')
                                            for t in kinds), 10.0)
    for topic in kinds:
        (info,) = node.get_publishers_info_by_topic(f'/{topic}')
        assert str(info.topic_type_hash).startswith('RIHS01_')
        assert bag.type_hash(info.topic_type) == str(info.topic_type_hash), topic
    bag.close()
    node.destroy_node()


def test_a_stuck_recorder_leaves_the_repair_of_its_bag_behind(ros_context, tmp_path):
    """What its last words start: a repair that waits for the recorder's end, then runs."""
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag'))])
    pub = recorder.create_publisher(Header, 'probe', 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(recorder)

    def recorded() -> bool:
        pub.publish(Header())
        return recorder.bag.counts.get('/probe', 0) > 0
    assert spin_until(ex, recorded, timeout=10.0)
    recorder.bag.flush(0.0)  # on disk, never closed: what a stuck recorder leaves
    stand_in = subprocess.Popen(['sleep', '1'])  # for the recorder's own process
    try:
        repair = recorder.repair_when_gone(stand_in.pid)
        assert repair is not None
        assert repair.wait(timeout=30) == 0
        assert stand_in.poll() is not None, 'repaired before the writer was gone'
    finally:
        stand_in.kill()
        stand_in.wait()
    assert is_complete(tmp_path / 'bag')
    assert any(topic == '/probe' for topic, _, _ in messages(tmp_path / 'bag'))
    recorder.bag.closed = True  # repaired in its place: not to be written over
    recorder.destroy_node()
