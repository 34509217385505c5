"""Codecs between the plain domain types and standard common_interfaces messages.

The layouts are chosen so that a stock ``ros2 topic echo`` shows what each field means:

- time: float seconds <-> builtin_interfaces/Time, through integer nanoseconds (to 1 ns for
  runs under 10^6 s, beyond which a float of seconds cannot hold nanoseconds);
- :class:`UnicycleState` <-> nav_msgs/Odometry (``twist`` in the body frame, as REP 105 says);
- (v, w) <-> geometry_msgs/Twist (``linear.x``, ``angular.z``);
- :class:`Detection` <-> geometry_msgs/PoseWithCovarianceStamped (position and its 2x2
  covariance; orientation unknown, flagged by :data:`UNKNOWN_VARIANCE`);
- :class:`TargetState` <-> nav_msgs/Odometry with ``child_frame_id = target_<id>``, heading as
  orientation and speed as ``twist.linear.x`` (body frame);
- :class:`Capture` <-> nav_msgs/Odometry of the captured target, on the capturer's topic;
- :class:`Collision` <-> geometry_msgs/PointStamped on the pursuer's topic (``frame_id`` is the
  map; what was hit is logged);
- :class:`TrackEstimate` <-> nav_msgs/Odometry with ``child_frame_id = track_<id>``: position
  and heading as the pose, speed as ``twist.linear.x`` (body frame), the position covariance in
  the pose's and the velocity covariance, rotated into the body frame, in the twist's;
- track event counts {id: l} <-> std_msgs/Int32MultiArray, two labelled columns
  (``track_id``, ``events``), one row per live track;
- waypoints <-> nav_msgs/Path;
- the planner's decision {pursuer: (mode, target)} at a time <-> diagnostic_msgs/DiagnosticArray,
  one DiagnosticStatus per pursuer (``name`` ``pursuer_<i>``, ``message`` the mode, values
  ``mode`` and ``target``), stamped with the decision's sim time.
"""

import math
from typing import Any, Callable, Optional, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    PointStamped,
    Pose,
    PoseArray,
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    Twist,
)
from nav_msgs.msg import Odometry, Path
import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32MultiArray, MultiArrayDimension

from mp_msgs_py import cdr, names, validation
from mp_msgs_py.domain import (
    Capture,
    Collision,
    Detection,
    TargetState,
    TrackEstimate,
    UnicycleState,
)

UNKNOWN_VARIANCE = 1.0e6
"""Variance (m^2 or rad^2) written for components a message cannot know (REP 145 style)."""

_NS = 1_000_000_000
_UNREAD = object()
"""What :class:`Deferred` has not read yet (a decoder may return None)."""


class Deferred:
    """A message built only if something reads it as a message, not through a decoder.

    It holds its encoder and the encoder's arguments, which must not change afterwards (a
    real message is a copy of them when it is made): the in-process runner's messages, and
    a node's serialized ones (:func:`deserialized` of the bytes a raw subscription took). A
    decoder given one reads it without building it, once per message whoever reads it:
    the runner's through the same arithmetic as encoding then decoding (the same value to
    the last bit: :data:`_ROUND_TRIPS`), the node's from its bytes (:mod:`mp_msgs_py.cdr`:
    the values rclpy would give). Any other access (a field, a recorder) gets the real
    message, built once (:attr:`msg`).
    """

    __slots__ = ('encoder', 'args', '_msg', '_read', '_fields')

    def __init__(self, encoder: Callable[..., Any], *args: Any):
        self.encoder = encoder
        self.args = args
        self._msg = None
        self._fields = None
        # What was read, by decoder (by (decoder, extra) when it takes more than the
        # message): a reading with no extra is then one dict lookup (:func:`read`).
        self._read: dict = {}

    @property
    def msg(self) -> Any:
        """The real message (built at the first access)."""
        if self._msg is None:
            self._msg = self.encoder(*self.args)
        return self._msg

    @property
    def fields(self) -> Any:
        """What a decoder reads: the fields off the bytes if serialized, else :attr:`msg`."""
        if self._fields is None:
            view = cdr.view(*self.args) if self.encoder is deserialized else None
            self._fields = self.msg if view is None else view
        return self._fields

    def __getattr__(self, name: str) -> Any:
        # Only names that are not this class's own: a field of the real message.
        return getattr(self.msg, name)

    def read(self, fn: Callable[..., Any], *extra: Any) -> Any:
        """Return ``fn(message, *extra)``, computed once (``fn`` must be pure)."""
        key = (fn, extra) if extra else fn
        value = self._read.get(key, _UNREAD)
        if value is not _UNREAD:
            return value
        pure = _ROUND_TRIPS.get((self.encoder, fn))
        if pure is not None:
            value = pure(*self.args, *extra)
        elif fn in _DECODERS:  # a decoder with no round trip for this encoder
            value = fn(self.fields, *extra)
        else:  # a function of decoders (a decoding and its checks): they read this
            value = fn(self, *extra)
        self._read[key] = value
        return value


def deserialized(data: bytes, msg_type: type) -> Any:
    """Return the ``msg_type`` message serialized in ``data`` (a raw subscription's take).

    As a :class:`Deferred`'s encoder, ``Deferred(deserialized, data, msg_type)``: decoders
    read the bytes (:func:`mp_msgs_py.cdr.view`) and this runs only for other reads.
    """
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, msg_type)


def serialized_message(data: bytes, msg_type: type) -> Deferred:
    """Return what a node hands its ports for a message taken serialized (``raw=True``)."""
    return Deferred(deserialized, data, msg_type)


def message_fields(data: bytes, msg_type: type) -> Any:
    """Return the fields of a message taken serialized, read off its bytes if cdr can."""
    return serialized_message(data, msg_type).fields


def build(encoder: Callable[..., Any], *args: Any) -> Any:
    """Return the message ``encoder(*args)`` (a node's way; the runner's: :class:`Deferred`)."""
    return encoder(*args)


def read(msg: Any, fn: Callable[..., Any], *extra: Any) -> Any:
    """Return ``fn(msg, *extra)`` for a pure ``fn``, once per message of the runner."""
    if type(msg) is Deferred:
        # Most reads are of a value another reader computed (every pursuit and the planner
        # read the team's poses): one lookup here, without the method call.
        if not extra:
            value = msg._read.get(fn, _UNREAD)
            if value is not _UNREAD:
                return value
        return msg.read(fn, *extra)
    return fn(msg, *extra)


def _split_time(t: float) -> tuple[int, int]:
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f'time must be finite and >= 0, got {t}')
    ns = round(t * _NS)
    return ns // _NS, ns % _NS


def time_to_msg(t: float) -> Time:
    """Return ``t`` seconds as a builtin_interfaces/Time (rounded to the nanosecond)."""
    sec, nanosec = _split_time(t)
    return Time(sec=sec, nanosec=nanosec)


def _seconds(sec: int, nanosec: int) -> float:
    return sec + nanosec * 1e-9


def time_from_msg(msg: Time) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return _seconds(msg.sec, msg.nanosec)


def wire_time(t: float) -> float:
    """Return ``t`` as it reads back from a message (``time_from_msg(time_to_msg(t))``)."""
    return _seconds(*_split_time(t))


def nanoseconds(t: float) -> int:
    """Return ``t`` seconds as integer nanoseconds, as bags and rclpy stamps count them."""
    return round(t * _NS)


def clock_msg(t: float) -> Clock:
    """Return the rosgraph_msgs/Clock for simulation time ``t``."""
    return Clock(clock=time_to_msg(t))


def clock_time(msg: Clock) -> float:
    """Return the simulation time of a rosgraph_msgs/Clock."""
    if type(msg) is Deferred:
        return msg.read(clock_time)
    return time_from_msg(msg.clock)


def header_stamp(msg: Any) -> Optional[float]:
    """Return the stamp of ``msg``'s header in seconds (None: a message with no header)."""
    if type(msg) is Deferred:
        return msg.read(header_stamp)
    header = getattr(msg, 'header', None)
    stamp = getattr(header, 'stamp', None)
    return None if stamp is None else time_from_msg(stamp)


def _planar_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _yaw(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Return the quaternion of a rotation by ``yaw`` about z."""
    x, y, z, w = _planar_quaternion(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)


def quaternion_to_yaw(q: Quaternion) -> float:
    """Return the rotation about z of ``q`` (exact for planar rotations), in (-pi, pi]."""
    return _yaw(q.x, q.y, q.z, q.w)


def _wire_yaw(yaw: float) -> float:
    # The yaw read back from yaw_to_quaternion's quaternion.
    return _yaw(*_planar_quaternion(yaw))


def twist_to_msg(v: float, w: float) -> Twist:
    """Return a Twist commanding forward speed ``v`` (m/s) and turn rate ``w`` (rad/s)."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def twist_from_msg(msg: Twist) -> tuple[float, float]:
    """Return ``(v, w)`` of a Twist; the other components are meaningless for a unicycle."""
    if type(msg) is Deferred:
        return msg.read(twist_from_msg)
    return msg.linear.x, msg.angular.z


def _planar_covariance(xx: float, xy: float, yy: float, yaw_variance: float) -> list[float]:
    # Planar motion: z, roll and pitch are exactly zero, so their variances are 0.
    cov = [0.0] * 36
    cov[0], cov[1], cov[6], cov[7] = xx, xy, xy, yy
    cov[35] = yaw_variance
    return cov


def odometry_from_state(state: UnicycleState, stamp: float, child_frame_id: str) -> Odometry:
    """Return the Odometry of a pursuer (ground truth: zero covariance)."""
    msg = Odometry()
    msg.header.stamp = time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(state.x)
    msg.pose.pose.position.y = float(state.y)
    msg.pose.pose.orientation = yaw_to_quaternion(state.theta)
    msg.twist.twist = twist_to_msg(state.v, state.w)
    return msg


def state_from_odometry(msg: Odometry) -> tuple[float, UnicycleState]:
    """Return ``(stamp, state)`` of a pursuer's Odometry."""
    if type(msg) is Deferred:
        return msg.read(state_from_odometry)
    v, w = twist_from_msg(msg.twist.twist)
    p = msg.pose.pose.position
    state = UnicycleState(p.x, p.y, quaternion_to_yaw(msg.pose.pose.orientation), v, w)
    return time_from_msg(msg.header.stamp), state


def poses_to_msg(stamp: float, states: Sequence[UnicycleState]) -> PoseArray:
    """Return every pursuer's pose as a PoseArray in the map frame (pose i: pursuer i's)."""
    msg = PoseArray()
    msg.header.stamp = time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    for s in states:
        pose = Pose()
        pose.position.x = float(s.x)
        pose.position.y = float(s.y)
        pose.orientation = yaw_to_quaternion(s.theta)
        msg.poses.append(pose)
    return msg


def poses_from_msg(msg: PoseArray) -> tuple[float, list[tuple[float, float, float]]]:
    """Return ``(stamp, [(x, y, theta), ...])`` of a PoseArray (pose i: pursuer i's)."""
    if type(msg) is Deferred:
        return msg.read(poses_from_msg)
    return time_from_msg(msg.header.stamp), [
        (p.position.x, p.position.y, quaternion_to_yaw(p.orientation)) for p in msg.poses]


def detection_to_msg(det: Detection) -> PoseWithCovarianceStamped:
    """Return a detection as a PoseWithCovarianceStamped in the map frame."""
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = time_to_msg(det.stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.pose.pose.position.x = float(det.x)
    msg.pose.pose.position.y = float(det.y)
    xx, xy, _, yy = det.covariance
    msg.pose.covariance = _planar_covariance(xx, xy, yy, UNKNOWN_VARIANCE)
    return msg


def detection_from_msg(msg: PoseWithCovarianceStamped, sensor: int) -> Detection:
    """Return the detection in ``msg``, reported by ``sensor`` (known from the topic)."""
    if type(msg) is Deferred:
        return msg.read(detection_from_msg, sensor)
    c = msg.pose.covariance
    p = msg.pose.pose.position
    return Detection(time_from_msg(msg.header.stamp), sensor, p.x, p.y,
                     (float(c[0]), float(c[1]), float(c[6]), float(c[7])))


def target_to_msg(target: TargetState) -> Odometry:
    """Return a target's state as Odometry, ``child_frame_id`` naming the target."""
    msg = Odometry()
    msg.header.stamp = time_to_msg(target.stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.child_frame_id = names.target_frame(target.target_id)
    msg.pose.pose.position.x = float(target.x)
    msg.pose.pose.position.y = float(target.y)
    msg.pose.pose.orientation = yaw_to_quaternion(target.heading)
    msg.twist.twist.linear.x = target.speed
    return msg


def target_from_msg(msg: Odometry) -> TargetState:
    """Return the target state in an Odometry written by :func:`target_to_msg`."""
    if type(msg) is Deferred:
        return msg.read(target_from_msg)
    heading = quaternion_to_yaw(msg.pose.pose.orientation)
    speed = msg.twist.twist.linear.x
    p = msg.pose.pose.position
    return TargetState(names.parse_indexed(msg.child_frame_id, names.TARGET_PREFIX),
                       time_from_msg(msg.header.stamp), p.x, p.y,
                       speed * math.cos(heading), speed * math.sin(heading))


def capture_to_msg(capture: Capture, target: TargetState) -> Odometry:
    """Return a capture as the captured target's Odometry at the capture time."""
    return target_to_msg(TargetState(capture.target_id, capture.stamp, capture.x, capture.y,
                                     target.vx, target.vy))


def capture_from_msg(msg: Odometry, pursuer: int) -> Capture:
    """Return the capture in ``msg``, made by ``pursuer`` (known from the topic)."""
    if type(msg) is Deferred:
        return msg.read(capture_from_msg, pursuer)
    t = target_from_msg(msg)
    return Capture(t.stamp, t.target_id, pursuer, t.x, t.y)


def collision_to_msg(collision: Collision) -> PointStamped:
    """Return where a pursuer collided, as a PointStamped in the map frame."""
    msg = PointStamped()
    msg.header.stamp = time_to_msg(collision.stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.point.x = float(collision.x)
    msg.point.y = float(collision.y)
    return msg


def path_to_msg(stamp: float, waypoints: Sequence[Sequence[float]]) -> Path:
    """Return waypoints ``[(x, y), ...]`` as a Path, each pose facing the next waypoint."""
    msg = Path()
    msg.header.stamp = time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    for i, (x, y) in enumerate(waypoints):
        nxt = waypoints[i + 1] if i + 1 < len(waypoints) else None
        prv = waypoints[i - 1] if i > 0 else None
        if nxt is not None:
            yaw = math.atan2(nxt[1] - y, nxt[0] - x)
        elif prv is not None:
            yaw = math.atan2(y - prv[1], x - prv[0])
        else:
            yaw = 0.0
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x = float(x)
        pose.pose.position.y = float(y)
        pose.pose.orientation = yaw_to_quaternion(yaw)
        msg.poses.append(pose)
    return msg


def path_from_msg(msg: Path) -> tuple[float, list[tuple[float, float]]]:
    """Return ``(stamp, waypoints)`` of a Path."""
    if type(msg) is Deferred and msg.encoder is path_to_msg:
        # Not kept: a list each reader owns, as each reader of a real Path gets its own.
        return _path_round_trip(*msg.args)
    return time_from_msg(msg.header.stamp), [
        (p.pose.position.x, p.pose.position.y) for p in msg.poses]


def _rotate_cov(cov: tuple, angle: float) -> tuple[float, float, float]:
    """Return (xx, xy, yy) of a 2x2 covariance rotated by ``angle`` (R C R^T)."""
    c, s = math.cos(angle), math.sin(angle)
    xx, xy, _, yy = cov
    rxx = c * c * xx - 2 * c * s * xy + s * s * yy
    rxy = c * s * (xx - yy) + (c * c - s * s) * xy
    ryy = s * s * xx + 2 * c * s * xy + c * c * yy
    return rxx, rxy, ryy


def track_to_msg(track: TrackEstimate) -> Odometry:
    """Return a track estimate as Odometry (see the module doc)."""
    msg = Odometry()
    msg.header.stamp = time_to_msg(track.stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.child_frame_id = names.track_frame(track.track_id)
    heading = math.atan2(track.vy, track.vx)
    msg.pose.pose.position.x = float(track.x)
    msg.pose.pose.position.y = float(track.y)
    msg.pose.pose.orientation = yaw_to_quaternion(heading)
    xx, xy, _, yy = track.position_cov
    msg.pose.covariance = _planar_covariance(xx, xy, yy, UNKNOWN_VARIANCE)
    msg.twist.twist.linear.x = math.hypot(track.vx, track.vy)
    bxx, bxy, byy = _rotate_cov(track.velocity_cov, -heading)
    msg.twist.covariance = _planar_covariance(bxx, bxy, byy, UNKNOWN_VARIANCE)
    return msg


def track_from_msg(msg: Odometry) -> TrackEstimate:
    """Return the track estimate in an Odometry written by :func:`track_to_msg`."""
    if type(msg) is Deferred:
        return msg.read(track_from_msg)
    heading = quaternion_to_yaw(msg.pose.pose.orientation)
    speed = msg.twist.twist.linear.x
    p, c, tc = msg.pose.pose.position, msg.pose.covariance, msg.twist.covariance
    vxx, vxy, vyy = _rotate_cov((tc[0], tc[1], tc[6], tc[7]), heading)
    return TrackEstimate(names.parse_indexed(msg.child_frame_id, names.TRACK_PREFIX),
                         time_from_msg(msg.header.stamp), p.x, p.y,
                         speed * math.cos(heading), speed * math.sin(heading),
                         (float(c[0]), float(c[1]), float(c[6]), float(c[7])),
                         (vxx, vxy, vxy, vyy))


def events_to_msg(events: dict[int, int]) -> Int32MultiArray:
    """Return {track id: event count} as an Int32MultiArray of rows (track_id, events)."""
    msg = Int32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='tracks', size=len(events), stride=2 * len(
        events)), MultiArrayDimension(label='track_id,events', size=2, stride=2)]
    msg.data = [int(v) for tid in sorted(events) for v in (tid, events[tid])]
    return msg


def events_from_msg(msg: Int32MultiArray) -> dict[int, int]:
    """Return {track id: event count} of an array written by :func:`events_to_msg`."""
    data = events_data(msg)
    return {data[i]: data[i + 1] for i in range(0, len(data) - 1, 2)}


def events_data(msg: Int32MultiArray) -> list[int]:
    """Return the values of an Int32MultiArray."""
    if type(msg) is Deferred:
        return list(msg.read(events_data))
    return list(msg.data)


def status_to_msg(stamp: float, modes: dict[int, str], targets: dict[int, int]
                  ) -> DiagnosticArray:
    """Return every pursuer's mode and target at ``stamp`` as a DiagnosticArray."""
    msg = DiagnosticArray()
    msg.header.stamp = time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    for i in sorted(modes):
        msg.status.append(DiagnosticStatus(
            level=DiagnosticStatus.OK, name=names.pursuer_namespace(i), message=modes[i],
            values=[KeyValue(key='mode', value=modes[i]),
                    KeyValue(key='target', value=str(targets[i]))]))
    return msg


def status_from_msg(msg: DiagnosticArray) -> tuple[float, dict[int, tuple[str, int]]]:
    """Return ``(stamp, {pursuer: (mode, target)})`` of :func:`status_to_msg`'s array."""
    if type(msg) is Deferred:
        return msg.read(status_from_msg)
    out = {}
    for s in msg.status:
        values = {kv.key: kv.value for kv in s.values}
        out[names.parse_indexed(s.name, names.PURSUER_PREFIX)] = (values['mode'],
                                                                  int(values['target']))
    return time_from_msg(msg.header.stamp), out


# What a decoder reads back from what an encoder wrote, computed without the message: the
# same operations on the same values as the encoder's setters and the decoder's reads (a
# float field keeps the float it is given, a covariance array holds float64 and reads back
# numpy scalars, an int32 array ints), so the values are the same to the last bit.

def _odometry_round_trip(state: UnicycleState, stamp: float, _frame: str
                         ) -> tuple[float, UnicycleState]:
    return wire_time(stamp), UnicycleState(float(state.x), float(state.y),
                                           _wire_yaw(state.theta), float(state.v),
                                           float(state.w))


def _poses_round_trip(stamp: float, states: Sequence[UnicycleState]
                      ) -> tuple[float, list[tuple[float, float, float]]]:
    return wire_time(stamp), [(float(s.x), float(s.y), _wire_yaw(s.theta)) for s in states]


def _detection_round_trip(det: Detection, sensor: int) -> Detection:
    xx, xy, _, yy = det.covariance
    return Detection(wire_time(det.stamp), sensor, float(det.x), float(det.y),
                     (float(xx), float(xy), float(xy), float(yy)))


def _target_round_trip(target: TargetState) -> TargetState:
    heading, speed = _wire_yaw(target.heading), target.speed
    return TargetState(names.parse_indexed(names.target_frame(target.target_id),
                                           names.TARGET_PREFIX),
                       wire_time(target.stamp), float(target.x), float(target.y),
                       speed * math.cos(heading), speed * math.sin(heading))


def _track_round_trip(track: TrackEstimate) -> TrackEstimate:
    heading = math.atan2(track.vy, track.vx)
    back, speed = _wire_yaw(heading), math.hypot(track.vx, track.vy)
    xx, xy, _, yy = track.position_cov
    bxx, bxy, byy = (np.float64(v) for v in _rotate_cov(track.velocity_cov, -heading))
    vxx, vxy, vyy = _rotate_cov((bxx, bxy, bxy, byy), back)
    return TrackEstimate(names.parse_indexed(names.track_frame(track.track_id),
                                             names.TRACK_PREFIX),
                         wire_time(track.stamp), float(track.x), float(track.y),
                         speed * math.cos(back), speed * math.sin(back),
                         (float(xx), float(xy), float(xy), float(yy)), (vxx, vxy, vxy, vyy))


def _path_round_trip(stamp: float, waypoints: Sequence[Sequence[float]]
                     ) -> tuple[float, list[tuple[float, float]]]:
    return wire_time(stamp), [(float(x), float(y)) for x, y in waypoints]


def _status_round_trip(stamp: float, modes: dict[int, str], targets: dict[int, int]
                       ) -> tuple[float, dict[int, tuple[str, int]]]:
    return wire_time(stamp), {
        names.parse_indexed(names.pursuer_namespace(i), names.PURSUER_PREFIX):
        (modes[i], int(str(targets[i]))) for i in sorted(modes)}


_ROUND_TRIPS: dict[tuple[Callable, Callable], Callable] = {
    (clock_msg, clock_time): wire_time,
    (twist_to_msg, twist_from_msg): lambda v, w: (float(v), float(w)),
    (odometry_from_state, state_from_odometry): _odometry_round_trip,
    (poses_to_msg, poses_from_msg): _poses_round_trip,
    (detection_to_msg, detection_from_msg): _detection_round_trip,
    (target_to_msg, target_from_msg): _target_round_trip,
    (track_to_msg, track_from_msg): _track_round_trip,
    (events_to_msg, events_data): lambda events: [
        int(v) for tid in sorted(events) for v in (tid, events[tid])],
    (status_to_msg, status_from_msg): _status_round_trip,
}
"""``(encoder, decoder) -> round trip``: what :class:`Deferred` reads without its message."""
_DECODERS = {decoder for _, decoder in _ROUND_TRIPS} | {capture_from_msg, header_stamp}
"""The decoders that take a :class:`Deferred` (through :meth:`Deferred.read`)."""


# Decoded and checked, as the ports take them: pure functions of a message, so a Deferred
# message computes each once for all its readers (:func:`read`), whichever stage reads it.
def checked_odometry(msg: Odometry) -> tuple[float, UnicycleState]:
    """Return an odometry's ``(stamp, state)`` (ValueError when not a valid state)."""
    return validation.odometry(*state_from_odometry(msg))


def checked_poses(msg: PoseArray, n: int) -> tuple[float, list[UnicycleState]]:
    """Return a team of ``n``'s ``(stamp, poses)``, each a state at rest (ValueError if not).

    Poses only: a PoseArray has no twist, so ``v`` and ``w`` are 0. One pose per pursuer.
    """
    t, poses = validation.poses(*poses_from_msg(msg), n)
    return t, [UnicycleState(x, y, theta) for x, y, theta in poses]


def checked_track(msg: Odometry) -> TrackEstimate:
    """Return a track estimate (ValueError when not a valid estimate)."""
    return validation.track(track_from_msg(msg))
