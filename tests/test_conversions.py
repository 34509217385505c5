"""Round trips of every codec between domain types and standard messages."""

import math

from hypothesis import given, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from mp_msgs_py import cdr, conversions as cv, names
from mp_msgs_py.domain import (
    Capture,
    Collision,
    Detection,
    TargetState,
    TrackEstimate,
    UnicycleState,
)

coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-math.pi + 1e-9, math.pi, allow_nan=False)
stamp = st.floats(0.0, 1e6, allow_nan=False)
positive = st.floats(1e-6, 1e3, allow_nan=False)


def wire(msg):
    """Send a message through CDR, as DDS does, and back."""
    return deserialize_message(serialize_message(msg), type(msg))


@given(st.integers(0, 10**15))  # 10^6 s: float seconds keep 1 ns up to there
def test_time_round_trip_exact_to_the_nanosecond(ns):
    t = ns * 1e-9
    msg = cv.time_to_msg(t)
    assert 0 <= msg.nanosec < 10**9
    assert abs(cv.nanoseconds(cv.time_from_msg(msg)) - ns) <= 1  # float seconds: 1 ns


@pytest.mark.parametrize('bad', [-1.0, math.nan, math.inf])
def test_time_rejects_negative_and_non_finite(bad):
    with pytest.raises(ValueError):
        cv.time_to_msg(bad)


@given(angle)
def test_yaw_quaternion_round_trip(yaw):
    q = cv.yaw_to_quaternion(yaw)
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-12)
    back = cv.quaternion_to_yaw(q)
    assert abs(math.remainder(back - yaw, 2 * math.pi)) < 1e-9


@given(coord, coord)
def test_twist_round_trip(v, w):
    assert cv.twist_from_msg(wire(cv.twist_to_msg(v, w))) == (v, w)


@given(coord, coord, angle, coord, coord, stamp)
def test_odometry_round_trip(x, y, th, v, w, t):
    msg = wire(cv.odometry_from_state(UnicycleState(x, y, th, v, w), t, 'pursuer_3/base_link'))
    assert msg.header.frame_id == names.MAP_FRAME
    assert msg.child_frame_id == 'pursuer_3/base_link'
    t2, s = cv.state_from_odometry(msg)
    assert abs(t2 - t) < 1e-9 * max(1.0, t)
    assert (s.x, s.y, s.v, s.w) == (x, y, v, w)
    assert abs(math.remainder(s.theta - th, 2 * math.pi)) < 1e-9


@given(st.lists(st.tuples(coord, coord, angle), max_size=8), stamp)
def test_team_poses_round_trip_as_each_odometry_does(team, t):
    states = [UnicycleState(x, y, th, 0.5, -0.25) for x, y, th in team]
    msg = wire(cv.poses_to_msg(t, states))
    assert msg.header.frame_id == names.MAP_FRAME
    t2, poses = cv.poses_from_msg(msg)
    assert t2 == cv.time_from_msg(msg.header.stamp) and len(poses) == len(states)
    for (x, y, th), s in zip(poses, states):
        # The same values, to the bit, as the pursuer's own odometry gives.
        t3, odom = cv.state_from_odometry(wire(cv.odometry_from_state(s, t, 'base_link')))
        assert (t3, x, y, th) == (t2, odom.x, odom.y, odom.theta)


@given(stamp, st.integers(0, 50), coord, coord, positive, st.floats(-0.5, 0.5), positive)
def test_detection_round_trip(t, sensor, x, y, sxx, rho, syy):
    sxy = rho * math.sqrt(sxx * syy)
    det = Detection(t, sensor, x, y, (sxx, sxy, sxy, syy))
    msg = wire(cv.detection_to_msg(det))
    cov = msg.pose.covariance
    assert cov[35] == cv.UNKNOWN_VARIANCE  # yaw unknown, shown as such by ros2 topic echo
    assert cov[14] == 0.0  # planar: z known
    back = cv.detection_from_msg(msg, sensor)
    assert (back.sensor, back.x, back.y, back.covariance) == (sensor, x, y, det.covariance)
    assert abs(back.stamp - t) < 1e-9 * max(1.0, t)


@given(st.integers(0, 10**6), stamp, coord, coord, positive, angle)
def test_target_round_trip(tid, t, x, y, speed, heading):
    target = TargetState(tid, t, x, y, speed * math.cos(heading), speed * math.sin(heading))
    msg = wire(cv.target_to_msg(target))
    assert msg.child_frame_id == f'target_{tid}'
    assert math.isclose(msg.twist.twist.linear.x, speed, rel_tol=1e-12)
    back = cv.target_from_msg(msg)
    assert (back.target_id, back.x, back.y) == (tid, x, y)
    assert math.isclose(back.vx, target.vx, rel_tol=1e-9, abs_tol=1e-9 * speed)
    assert math.isclose(back.vy, target.vy, rel_tol=1e-9, abs_tol=1e-9 * speed)


def test_capture_round_trip():
    cap = Capture(12.5, 3, 1, 4.0, -2.0)
    msg = wire(cv.capture_to_msg(cap, TargetState(3, 12.5, 4.0, -2.0, 0.1, 0.2)))
    assert cv.capture_from_msg(msg, 1) == cap


def test_collision_message_holds_place_and_time():
    msg = wire(cv.collision_to_msg(Collision(3.25, 2, 'obstacle_1', 1.5, 2.5)))
    assert (msg.point.x, msg.point.y, cv.time_from_msg(msg.header.stamp)) == (1.5, 2.5, 3.25)
    assert msg.header.frame_id == names.MAP_FRAME


@given(st.lists(st.tuples(coord, coord), min_size=0, max_size=20), stamp)
def test_path_round_trip(points, t):
    msg = wire(cv.path_to_msg(t, points))
    t2, back = cv.path_from_msg(msg)
    assert back == points
    assert abs(t2 - t) < 1e-9 * max(1.0, t)


def test_path_poses_face_the_next_waypoint():
    msg = cv.path_to_msg(0.0, [(0, 0), (0, 1), (1, 1)])
    yaws = [cv.quaternion_to_yaw(p.pose.orientation) for p in msg.poses]
    assert yaws == pytest.approx([math.pi / 2, 0.0, 0.0])


def test_clock_message():
    assert cv.time_from_msg(cv.clock_msg(1.25).clock) == 1.25


@pytest.mark.parametrize('name,prefix,index', [
    ('pursuer_0', 'pursuer_', 0), ('pursuer_12/odom', 'pursuer_', 12),
    ('target_7', 'target_', 7)])
def test_parse_indexed(name, prefix, index):
    assert names.parse_indexed(name, prefix) == index


@pytest.mark.parametrize('name', ['pursuer_', 'pursuer_x', 'target_1', 'pursuer_-1'])
def test_parse_indexed_rejects(name):
    with pytest.raises(ValueError):
        names.parse_indexed(name, 'pursuer_')


def test_topic_names_are_relative_except_clock():
    assert names.pursuer_topic(2, names.CMD_VEL) == 'pursuer_2/cmd_vel'
    for topic in (names.CMD_VEL, names.ODOM, names.DETECTIONS, names.GROUND_TRUTH_TARGETS,
                  names.TARGET_EXITS, names.WORLD_MARKERS, names.SIM_MARKERS):
        assert not topic.startswith('/')
    assert names.CLOCK == '/clock'


@given(st.integers(0, 10**6), stamp, coord, coord, positive, angle,
       st.tuples(positive, st.floats(-0.9, 0.9), positive),
       st.tuples(positive, st.floats(-0.9, 0.9), positive))
def test_track_round_trip(tid, t, x, y, speed, heading, pc, vc):
    from mp_msgs_py.domain import TrackEstimate

    def cov(a, rho, b):
        xy = rho * math.sqrt(a * b)
        return (a, xy, xy, b)
    track = TrackEstimate(tid, t, x, y, speed * math.cos(heading), speed * math.sin(heading),
                          cov(*pc), cov(*vc))
    msg = wire(cv.track_to_msg(track))
    assert msg.child_frame_id == f'track_{tid}'
    back = cv.track_from_msg(msg)
    assert (back.track_id, back.x, back.y, back.position_cov) == (
        tid, x, y, track.position_cov)
    assert (back.vx, back.vy) == pytest.approx((track.vx, track.vy), abs=1e-9 * speed)
    scale = max(track.velocity_cov)
    assert back.velocity_cov == pytest.approx(track.velocity_cov, abs=1e-9 * scale)
    assert track.at(t + 2.0) == pytest.approx((x + 2 * track.vx, y + 2 * track.vy))


@given(st.dictionaries(st.integers(0, 10**6), st.integers(0, 100), max_size=20))
def test_events_round_trip(events):
    msg = wire(cv.events_to_msg(events))
    assert cv.events_from_msg(msg) == events
    assert msg.layout.dim[1].label == 'track_id,events'


def _bits(value):
    """``value`` with every float as its type and bits: equal means the same to the last bit."""
    if isinstance(value, (list, tuple)):
        return type(value), tuple(_bits(v) for v in value)
    if isinstance(value, dict):
        return dict, tuple((_bits(k), _bits(v)) for k, v in value.items())
    if hasattr(value, '__dataclass_fields__'):
        return type(value), tuple(_bits(getattr(value, f)) for f in value.__dataclass_fields__)
    if isinstance(value, float):
        return type(value), float(value).hex()
    return type(value), value


weird = st.one_of(coord, st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, math.pi,
                                          -math.pi, math.pi / 2, -math.pi / 2]))
cov = st.tuples(positive, st.floats(-0.99, 0.99), positive).map(
    lambda c: (c[0], c[1] * math.sqrt(c[0] * c[2]), c[1] * math.sqrt(c[0] * c[2]), c[2]))


@given(st.data())
def test_deferred_messages_read_back_what_the_messages_do(data):
    # Each decoder reads a Deferred message without building it (its round trip); the value
    # must be the one the real message gives, float for float and type for type.
    d = data.draw
    state = UnicycleState(d(weird), d(weird), d(weird), d(weird), d(weird))
    target = TargetState(d(st.integers(0, 99)), d(stamp), d(weird), d(weird), d(weird),
                         d(weird))
    track = TrackEstimate(d(st.integers(0, 10**6)), d(stamp), d(weird), d(weird),
                             d(weird), d(weird), d(cov), d(cov))
    det = Detection(d(stamp), d(st.integers(0, 9)), d(weird), d(weird),
                    d(st.one_of(cov, st.just((0.0, 0.0, 0.0, 0.0)))))
    events = d(st.dictionaries(st.integers(0, 10**6), st.integers(0, 10**6), max_size=5))
    modes = {i: d(st.sampled_from(['detect', 'observe', 'pursue'])) for i in range(3)}
    targets = {i: d(st.integers(-1, 50)) for i in range(3)}
    path = d(st.lists(st.tuples(weird, weird), max_size=6))
    t = d(stamp)
    cases = [(cv.clock_msg, (t,), cv.clock_time, ()),
             (cv.twist_to_msg, (d(weird), d(weird)), cv.twist_from_msg, ()),
             (cv.odometry_from_state, (state, t, 'base_link'), cv.state_from_odometry, ()),
             (cv.poses_to_msg, (t, [state, UnicycleState(d(weird), d(weird), d(weird))]),
              cv.poses_from_msg, ()),
             (cv.detection_to_msg, (det,), cv.detection_from_msg, (det.sensor,)),
             (cv.target_to_msg, (target,), cv.target_from_msg, ()),
             (cv.capture_to_msg, (Capture(t, target.target_id, 2, target.x, target.y),
                                  target), cv.capture_from_msg, (2,)),
             (cv.track_to_msg, (track,), cv.track_from_msg, ()),
             (cv.events_to_msg, (events,), cv.events_from_msg, ()),
             (cv.status_to_msg, (t, modes, targets), cv.status_from_msg, ()),
             (cv.path_to_msg, (t, path), cv.path_from_msg, ())]
    for encoder, args, decoder, extra in cases:
        deferred = cv.Deferred(encoder, *args)
        got = decoder(deferred, *extra)
        assert deferred._msg is None or decoder is cv.capture_from_msg, encoder.__name__
        assert _bits(got) == _bits(decoder(encoder(*args), *extra)), encoder.__name__
        assert _bits(decoder(deferred, *extra)) == _bits(got)  # and again (kept)
        # A node's message taken serialized: read off its bytes, what rclpy's message gives.
        real = encoder(*args)
        data = serialize_message(real)
        taken = cv.serialized_message(data, type(real))
        assert _bits(decoder(taken, *extra)) == _bits(
            decoder(deserialize_message(data, type(real)), *extra)), encoder.__name__
        assert taken._msg is None or not cdr.readable(type(real)), encoder.__name__


def test_a_deferred_message_is_read_once_and_is_the_message_field_by_field():
    calls = []

    def checked(msg):
        calls.append(msg)
        return cv.state_from_odometry(msg)[1]
    state = UnicycleState(1.0, 2.0, 0.5, 0.25, -0.1)
    deferred = cv.Deferred(cv.odometry_from_state, state, 3.25, 'pursuer_0/base_link')
    assert cv.read(deferred, checked) is cv.read(deferred, checked)
    assert len(calls) == 1 and deferred._msg is None
    real = cv.odometry_from_state(state, 3.25, 'pursuer_0/base_link')
    # Anything but a decoder gets the real message, built once.
    assert deferred.child_frame_id == real.child_frame_id
    assert deferred.msg is deferred.msg and deferred.msg == real
    assert wire(deferred.msg) == real
    # A real message is read every time (the nodes' messages are their own).
    cv.read(real, checked)
    cv.read(real, checked)
    assert len(calls) == 3
