"""The CDR reader (mp_msgs_py.cdr) against rclpy's own deserialization, on any message."""

import struct

from geometry_msgs.msg import Pose, PoseArray, PoseWithCovarianceStamped, Twist
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header, Int32MultiArray, MultiArrayDimension, String

from mp_msgs_py import cdr, conversions as cv

double = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308]))
# Any text, NULs and characters of every plane included (rclpy reads up to the first NUL).
text = st.text(max_size=12)
int32 = st.integers(-2**31, 2**31 - 1)
uint32 = st.integers(0, 2**32 - 1)


def _fields(msg, view, path=''):
    """Assert that ``view`` has every field of ``msg`` with the same value, bit for bit."""
    if hasattr(msg, 'get_fields_and_field_types'):
        for name in msg.get_fields_and_field_types():
            _fields(getattr(msg, name), getattr(view, name), f'{path}.{name}')
    elif isinstance(msg, np.ndarray):
        assert isinstance(view, np.ndarray) and view.dtype == msg.dtype, path
        assert view.tobytes() == msg.tobytes(), path
    elif isinstance(msg, (list, tuple)) or type(msg).__name__ == 'array':
        assert type(view) is type(msg) and len(view) == len(msg), (path, type(view))
        for i, (a, b) in enumerate(zip(msg, view)):
            _fields(a, b, f'{path}[{i}]')
    elif isinstance(msg, float):
        assert type(view) is float and struct.pack('<d', view) == struct.pack('<d', msg), (
            path, msg, view)
    else:
        assert type(view) is type(msg) and view == msg, (path, msg, view)


@st.composite
def headers(draw):
    h = Header(frame_id=draw(text))
    h.stamp.sec, h.stamp.nanosec = draw(int32), draw(uint32)
    return h


@st.composite
def poses(draw):
    p = Pose()
    p.position.x, p.position.y, p.position.z = draw(double), draw(double), draw(double)
    o = p.orientation
    o.x, o.y, o.z, o.w = draw(double), draw(double), draw(double), draw(double)
    return p


@st.composite
def odometries(draw):
    msg = Odometry(header=draw(headers()), child_frame_id=draw(text))
    msg.pose.pose = draw(poses())
    msg.pose.covariance = draw(st.lists(double, min_size=36, max_size=36))
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = draw(double), draw(double), draw(double)
    t.angular.x, t.angular.y, t.angular.z = draw(double), draw(double), draw(double)
    msg.twist.covariance = draw(st.lists(double, min_size=36, max_size=36))
    return msg


@st.composite
def twists(draw):
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = draw(double), draw(double), draw(double)
    msg.angular.x, msg.angular.y, msg.angular.z = draw(double), draw(double), draw(double)
    return msg


@st.composite
def pose_arrays(draw):
    return PoseArray(header=draw(headers()), poses=draw(st.lists(poses(), max_size=6)))


@st.composite
def detections(draw):
    msg = PoseWithCovarianceStamped(header=draw(headers()))
    msg.pose.pose = draw(poses())
    msg.pose.covariance = draw(st.lists(double, min_size=36, max_size=36))
    return msg


@st.composite
def int32_arrays(draw):
    msg = Int32MultiArray()
    msg.layout.dim = draw(st.lists(st.builds(MultiArrayDimension, label=text, size=uint32,
                                             stride=uint32), max_size=3))
    msg.layout.data_offset = draw(uint32)
    msg.data = draw(st.lists(int32, max_size=9))
    return msg


ANY_MESSAGE = st.one_of(headers(), twists(), odometries(), pose_arrays(), detections(),
                        int32_arrays())


@settings(max_examples=300)
@given(ANY_MESSAGE)
def test_the_view_of_a_message_is_what_rclpy_reads(msg):
    data = serialize_message(msg)
    view = cdr.view(data, type(msg))
    assert view is not None
    _fields(deserialize_message(data, type(msg)), view)


@settings(max_examples=60)
@given(ANY_MESSAGE)
def test_a_cut_message_is_not_read(msg):
    # Every prefix is either refused (the caller then asks rclpy) or, cut in the trailing
    # padding only, read the same.
    data = serialize_message(msg)
    whole = deserialize_message(data, type(msg))
    for end in range(len(data)):
        view = cdr.view(data[:end], type(msg))
        if view is not None:
            _fields(whole, view)


def test_other_encodings_and_types_are_left_to_rclpy():
    msg = Twist()
    msg.linear.x = 1.5
    data = serialize_message(msg)
    assert data[:2] == b'\x00\x01'  # little-endian CDR, as Fast DDS writes it here
    big_endian = b'\x00\x00' + data[2:4] + struct.pack('>6d', 1.5, 0, 0, 0, 0, 0)
    assert cdr.view(big_endian, Twist) is None
    assert cdr.view(b'\x00\x07\x00\x00' + data[4:], Twist) is None  # XCDR2
    assert not cdr.readable(String)
    assert cdr.view(serialize_message(String(data='x')), String) is None
    assert cdr.readable(Odometry) and cdr.readable(Header)


def test_a_serialized_message_is_decoded_from_its_bytes_and_built_only_when_read_otherwise():
    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = 12, 500_000_000
    odom.child_frame_id = 'pursuer_3/base_link'
    odom.pose.pose.position.x, odom.pose.pose.orientation.w = 2.5, 1.0
    msg = cv.serialized_message(serialize_message(odom), Odometry)
    stamp, state = cv.read(msg, cv.checked_odometry)
    assert (stamp, state.x, state.theta) == (12.5, 2.5, 0.0)
    assert cv.header_stamp(msg) == 12.5
    assert msg._msg is None  # decoders read the bytes
    assert msg.child_frame_id == 'pursuer_3/base_link' and msg.msg == odom  # a field: built
    # Bytes cdr does not read (here: flagged big-endian) are deserialized by rclpy for the
    # decoders, whatever that gives.
    data = b'\x00\x00\x00\x00' + serialize_message(odom)[4:]
    assert _outcome(cv.state_from_odometry, cv.serialized_message(data, Odometry)) == \
        _outcome(lambda d: cv.state_from_odometry(deserialize_message(d, Odometry)), data)


def _outcome(fn, arg):
    try:
        return fn(arg)
    except Exception as exc:  # noqa: BLE001 (what fails is compared, whatever it is)
        return type(exc)


def test_header_stamp_reads_any_message():
    h = Header()
    h.stamp.sec = 3
    odom = Odometry(header=h)
    assert cv.header_stamp(odom) == 3.0
    assert cv.header_stamp(Twist()) is None and cv.header_stamp(h) is None
    assert cv.header_stamp(cv.serialized_message(serialize_message(Twist()), Twist)) is None
    assert cv.header_stamp(cv.serialized_message(serialize_message(odom), Odometry)) == 3.0


@pytest.mark.parametrize('s', [b'ab\x00cd\x00', b'\xff\xfeok\x00', b'caf\xc3\xa9\x00', b'\x00',
                               b'\xc3\x00', b'ab', b'abc', b'a\x00b', b'\x00\x00'])
def test_strings_another_writer_may_send_read_as_rclpy_reads_them(s):
    # rclpy's own writer ends a string with its one NUL, in UTF-8; another DDS writer may put
    # a NUL inside, none at the end, or bytes that are not UTF-8.
    data = b'\x00\x01\x00\x00' + struct.pack('<iII', 1, 2, len(s)) + s
    data += b'\x00' * (-len(data) % 4)
    _fields(deserialize_message(data, Header), cdr.view(data, Header))


@pytest.mark.ros
def test_the_stage_nodes_take_what_cdr_reads_serialized(ros_context):
    from mp_planner.planner_node import PlannerNode
    from mp_pursuit.pursuit_node import PursuitNode
    from mp_sim.sim_node import SimNode
    from mp_tracker.tracker_node import TrackerNode
    nodes = [SimNode(context=ros_context), TrackerNode(context=ros_context),
             PlannerNode(context=ros_context),
             PursuitNode(context=ros_context, namespace='pursuer_0')]
    try:
        for node in nodes:
            subs = node._io.subscriptions.values()
            assert [s.raw for s in subs] == [cdr.readable(s.msg_type) for s in subs]
            assert any(s.raw for s in subs), node.get_name()
    finally:
        for node in nodes:
            node.destroy_node()
