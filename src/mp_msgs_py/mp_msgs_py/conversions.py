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
from typing import Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    PointStamped,
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    Twist,
)
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32MultiArray, MultiArrayDimension

from mp_msgs_py import names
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


def time_to_msg(t: float) -> Time:
    """Return ``t`` seconds as a builtin_interfaces/Time (rounded to the nanosecond)."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f'time must be finite and >= 0, got {t}')
    ns = round(t * _NS)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def time_from_msg(msg: Time) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return msg.sec + msg.nanosec * 1e-9


def nanoseconds(t: float) -> int:
    """Return ``t`` seconds as integer nanoseconds, as bags and rclpy stamps count them."""
    return round(t * _NS)


def clock_msg(t: float) -> Clock:
    """Return the rosgraph_msgs/Clock for simulation time ``t``."""
    return Clock(clock=time_to_msg(t))


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Return the quaternion of a rotation by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Quaternion) -> float:
    """Return the rotation about z of ``q`` (exact for planar rotations), in (-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def twist_to_msg(v: float, w: float) -> Twist:
    """Return a Twist commanding forward speed ``v`` (m/s) and turn rate ``w`` (rad/s)."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def twist_from_msg(msg: Twist) -> tuple[float, float]:
    """Return ``(v, w)`` of a Twist; the other components are meaningless for a unicycle."""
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
    v, w = twist_from_msg(msg.twist.twist)
    p = msg.pose.pose.position
    state = UnicycleState(p.x, p.y, quaternion_to_yaw(msg.pose.pose.orientation), v, w)
    return time_from_msg(msg.header.stamp), state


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
    data = list(msg.data)
    return {data[i]: data[i + 1] for i in range(0, len(data) - 1, 2)}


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
    out = {}
    for s in msg.status:
        values = {kv.key: kv.value for kv in s.values}
        out[names.parse_indexed(s.name, names.PURSUER_PREFIX)] = (values['mode'],
                                                                  int(values['target']))
    return time_from_msg(msg.header.stamp), out
