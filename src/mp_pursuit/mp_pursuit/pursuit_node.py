"""The ``pursuit`` node (one per pursuer, in its namespace): from plans and tracks to cmd_vel.

Assigned a target (``target`` >= 0), it intercepts that track on the minimal-time path
(re-solved every step), going around obstacles (a visibility-graph route) when the straight
part would cross one, and tracks it once close. Otherwise it follows its ``plan``. A
watchdog stops the robot (zero ``cmd_vel``) when its odometry, plan or track is stale.
With ``answer_odometry`` it answers each odometry message with one command, which the
simulator's lockstep mode waits for.
"""

from functools import partial
import math
import sys
from typing import Optional

from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import (
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from shapely.geometry import LineString, Point, Polygon
from shapely.prepared import prep
from std_msgs.msg import Int32

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.domain import TrackEstimate
from mp_msgs_py.nodes import ConfigurationError, float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario, ScenarioError
from mp_msgs_py.workspace import exit_time, free_space
from mp_pursuit.controllers import (
    follow_waypoints,
    intercept_command,
    Limits,
    TargetEstimate,
    wrap,
)
from mp_pursuit.detour import DetourPlanner
from mp_pursuit.intercept import path_points, Status

SEPARATION = 0.15
"""Clearance (m) kept between platforms, beyond their radii."""


class PursuitNode(Node):
    """Turns this pursuer's assignment, plan and the tracks into velocity commands."""

    def __init__(self, **kwargs):
        super().__init__('pursuit', **kwargs)
        self.declare_parameter('scenario', DEFAULT_SCENARIO, ParameterDescriptor(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('pursuer', -1, ParameterDescriptor(
            description='Index of this pursuer; -1 takes it from the namespace pursuer_<i>',
            integer_range=int_range(-1, 1000),
            read_only=True))
        self.declare_parameter('control_rate', 20.0, ParameterDescriptor(
            description='Commands per simulated second (unless answer_odometry)',
            floating_point_range=float_range(0.1, 1000.0), read_only=True))
        self.declare_parameter('answer_odometry', False, ParameterDescriptor(
            description='Answer each odometry message with one command (lockstep)',
            read_only=True))
        self.declare_parameter('odom_timeout', 0.5, ParameterDescriptor(
            description='Stop when the odometry is older than this (s, sim time; also wall '
            'seconds without any odometry)', floating_point_range=float_range(0.01, 60.0)))
        self.declare_parameter('plan_timeout', 30.0, ParameterDescriptor(
            description='Ignore a plan older than this (s)',
            floating_point_range=float_range(0.1, 3600.0)))
        self.declare_parameter('track_timeout', 2.0, ParameterDescriptor(
            description='Stop pursuing a track not updated for this long (s)',
            floating_point_range=float_range(0.05, 600.0)))
        self.declare_parameter('handover', 0.5, ParameterDescriptor(
            description='Distance (m) below which the pursuer tracks the target directly',
            floating_point_range=float_range(0.0, 5.0)))
        self.declare_parameter('waypoint_tolerance', 0.1, ParameterDescriptor(
            description='Distance (m) at which a waypoint counts as reached',
            floating_point_range=float_range(0.01, 5.0)))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        sc = load_scenario(self.get_parameter('scenario').value)
        index = self.get_parameter('pursuer').value
        if index < 0:
            try:
                index = names.parse_indexed(self.get_namespace().strip('/').rsplit('/', 1)[-1],
                                            names.PURSUER_PREFIX)
            except ValueError:
                raise ConfigurationError(
                    f'namespace {self.get_namespace()!r} is not pursuer_<i>: run it with '
                    '-r __ns:=/pursuer_<i> or set the parameter pursuer') from None
        if index >= len(sc.pursuers):
            raise ScenarioError(sc.source, 'pursuers', f'has no pursuer {index}')
        self.index = index
        self.spec = sc.pursuers[index]
        self._boundary = sc.boundary
        self._free = free_space(sc.boundary, sc.obstacles, self.spec.platform_radius)
        self._free_prep = prep(self._free)
        self._workspace = prep(Polygon(sc.boundary))
        self._detours: Optional[DetourPlanner] = None  # built on the first detour
        self._limits = Limits(self.spec.v_max, self.spec.w_max,
                              1.0 / self.get_parameter('control_rate').value)
        self._odom: Optional[tuple[float, object]] = None
        self._odom_wall = -math.inf
        self._plan: list[tuple[float, float]] = []
        self._plan_stamp = -math.inf
        self._target = names.NO_TARGET
        self._tracks: dict[int, TrackEstimate] = {}
        self._stopped_reason = ''
        self._goal: Optional[tuple[float, float]] = None  # where the robot wants to go now
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)

        self._cmd_pub = self.create_publisher(Twist, names.CMD_VEL, qos.COMMAND)
        self._point_pub = self.create_publisher(PointStamped, names.INTERCEPT_POINT,
                                                qos.LATCHED_STATE)
        self._path_pub = self.create_publisher(Path, names.INTERCEPT_PATH, qos.LATCHED_STATE)
        self.create_subscription(Odometry, names.ODOM, self._on_odom, qos.SENSOR_STREAM)
        self.create_subscription(Path, names.PLAN, self._on_plan, qos.LATCHED_STATE)
        self.create_subscription(Int32, names.TARGET, self._on_target, qos.LATCHED_STATE)
        self.create_subscription(
            Odometry, names.system_topic(self.get_namespace(), names.TRACKS_CONFIRMED),
            self._on_track, qos.SENSOR_STREAM)
        # The other robots are obstacles too: their platforms, from their odometry.
        self._others: dict[int, tuple[float, float, float]] = {}
        for j, other in enumerate(sc.pursuers):
            if j != index:
                self.create_subscription(
                    Odometry, names.system_topic(self.get_namespace(),
                                                 names.pursuer_topic(j, names.ODOM)),
                    partial(self._on_other, j, other.platform_radius), qos.SENSOR_STREAM)
        if not self.get_parameter('answer_odometry').value:
            self.create_timer(self._limits.dt, self._on_control)
        self.create_timer(0.1, self._on_watchdog, clock=self._wall)
        self.get_logger().info(f'pursuer_{index}: v_max {self.spec.v_max:g} m/s, w_max '
                               f'{self.spec.w_max:g} rad/s')

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'handover' and p.value > 1.0 and p.value > 4 * self.spec.turn_radius:
                return SetParametersResult(successful=False,
                                           reason='handover beyond 4 turn radii')
        return SetParametersResult(successful=True)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = cv.state_from_odometry(msg)
        self._odom_wall = self._wall.now().nanoseconds * 1e-9
        if self.get_parameter('answer_odometry').value:
            self._on_control()

    def _on_other(self, j: int, radius: float, msg: Odometry) -> None:
        _, s = cv.state_from_odometry(msg)
        self._others[j] = (s.x, s.y, radius)

    def _on_plan(self, msg: Path) -> None:
        self._plan_stamp, self._plan = cv.path_from_msg(msg)

    def _on_target(self, msg: Int32) -> None:
        if msg.data != self._target:
            self.get_logger().info(f'target: {"none" if msg.data < 0 else msg.data}')
        self._target = msg.data

    def _on_track(self, msg: Odometry) -> None:
        track = cv.track_from_msg(msg)
        self._tracks[track.track_id] = track

    def _stop(self, reason: str) -> None:
        self._cmd_pub.publish(cv.twist_to_msg(0.0, 0.0))
        if reason != self._stopped_reason:
            self.get_logger().warn(f'stopping: {reason}', throttle_duration_sec=2.0)
        self._stopped_reason = reason

    def _on_watchdog(self) -> None:
        wall = self._wall.now().nanoseconds * 1e-9
        if self._odom is not None and wall - self._odom_wall > max(
                1.0, self.get_parameter('odom_timeout').value):
            self._stop('no odometry')

    def _on_control(self) -> None:
        if self._odom is None:
            return
        stamp, s = self._odom
        now = max(self._now(), stamp)
        if now - stamp > self.get_parameter('odom_timeout').value:
            self._stop(f'odometry {now - stamp:.2f} s old')
            return
        self._goal = None
        if self._target != names.NO_TARGET:
            v, w = self._pursue(now, s)
        elif self._plan and now - self._plan_stamp <= self.get_parameter('plan_timeout').value:
            v, w, reached = follow_waypoints(s.x, s.y, s.theta, self._plan, self._limits,
                                             self.get_parameter('waypoint_tolerance').value)
            self._plan = self._plan[reached:]
            self._goal = self._plan[0] if self._plan else None
        else:
            v, w = 0.0, 0.0
        if v > 0.0 and not self._safe(s, v, w):
            v, w = self._avoid(s, v, w)
        self._stopped_reason = ''
        self._cmd_pub.publish(cv.twist_to_msg(v, w))

    def _safe(self, s, v: float, w: float, heading: Optional[float] = None) -> bool:
        """Return whether the next steps keep the platform in C_free and off other robots."""
        dt = 4.0 * self._limits.dt
        h = s.theta + 0.5 * w * dt if heading is None else heading
        x, y = s.x + v * dt * math.cos(h), s.y + v * dt * math.sin(h)
        if not self._free_prep.covers(LineString([(s.x, s.y), (x, y)])):
            return False
        need = self.spec.platform_radius + SEPARATION
        for ox, oy, r in self._others.values():
            gap = math.hypot(x - ox, y - oy)
            if gap < need + r and gap < math.hypot(s.x - ox, s.y - oy):
                return False  # closer than allowed, and closing in
        return True

    def _avoid(self, s, v: float, w: float) -> tuple[float, float]:
        """Steer to the clear heading nearest the goal's direction; rotate if none is clear.

        The candidates are measured from the goal's direction in the map frame (not from the
        robot's heading), so the choice stays the same while the robot turns towards it.
        """
        wanted = math.atan2(self._goal[1] - s.y, self._goal[0] - s.x) if self._goal \
            else s.theta + 0.5 * w * 4.0 * self._limits.dt
        v = max(v, 0.5 * self.spec.v_max)  # probe far enough to judge a heading
        for offset in (0.0, 0.5, -0.5, 1.0, -1.0, 1.5, -1.5, 2.0, -2.0, 2.6, -2.6, math.pi):
            heading = wanted + offset
            if self._safe(s, v, 0.0, heading):
                err = wrap(heading - s.theta)
                turn = max(-self.spec.w_max, min(self.spec.w_max, 3.0 * err))
                forward = v * math.cos(err) if abs(err) < math.pi / 4 else 0.0
                # The robot moves along its current heading while it turns: check that.
                return (forward if self._safe(s, forward, turn) else 0.0), turn
        # Boxed in: rotate (a rotation never moves the platform) until a heading clears.
        return 0.0, math.copysign(self.spec.w_max, w if w else 1.0)

    def _pursue(self, now: float, s) -> tuple[float, float]:
        track = self._tracks.get(self._target)
        if track is None or now - track.stamp > self.get_parameter('track_timeout').value:
            self._stop(f'no fresh estimate of track {self._target}')
            return 0.0, 0.0
        x, y = track.at(now)
        self._goal = (x, y)
        est = TargetEstimate(x, y, track.vx, track.vy)
        horizon = exit_time(self._boundary, x, y, track.vx, track.vy) if \
            self._workspace.covers(Point(x, y)) else 0.0
        v, w, sol = intercept_command(s.x, s.y, s.theta, est, self._limits, horizon,
                                      self.get_parameter('handover').value)
        if sol.status is Status.OK:
            path = path_points(s.x, s.y, s.theta, self.spec.v_max, self.spec.w_max, sol)
            if not self._free_prep.covers(LineString(path)):
                v, w, path = self._detour(s, (sol.x, sol.y))
            self._point_pub.publish(_point(now, sol.x, sol.y))
            self._path_pub.publish(cv.path_to_msg(now, path))
        elif sol.status is not Status.ALREADY_THERE:
            self.get_logger().warn(f'track {self._target}: no interception can be proven '
                                   f'({sol.status.value}): tracking it',
                                   throttle_duration_sec=5.0)
        return v, w

    def _detour(self, s, goal) -> tuple[float, float, list]:
        """Go around obstacles: the shortest route to the goal in C_free."""
        if self._detours is None:
            self._detours = DetourPlanner(self._free)
        route = self._detours.route((s.x, s.y), goal)
        if route is None:
            return 0.0, 0.0, [(s.x, s.y)]
        v, w, _ = follow_waypoints(s.x, s.y, s.theta, route, self._limits)
        return v, w, [(s.x, s.y), *route]


def _point(stamp: float, x: float, y: float) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = cv.time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.point.x, msg.point.y = float(x), float(y)
    return msg


def main(args: Optional[list[str]] = None) -> int:
    """Run one pursuit node until Ctrl-C."""
    return run(PursuitNode, 'pursuit', args)


if __name__ == '__main__':
    sys.exit(main())
