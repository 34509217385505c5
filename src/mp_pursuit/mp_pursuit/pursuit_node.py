"""The ``pursuit`` node (one per pursuer, in its namespace): from plans and tracks to cmd_vel.

Assigned a target (``target`` >= 0), it intercepts that track on the minimal-time path
(re-solved every step), going around obstacles (a visibility-graph route) when the straight
part would cross one, and tracks it once close. Otherwise it follows its ``plan``. A
watchdog stops the robot (zero ``cmd_vel``) when its odometry, plan or track is stale.
With ``answer_odometry`` it answers each odometry message with one command, which the
simulator's lockstep mode waits for; with ``wait_for_planner`` as well, it answers once the
planner has finished that step, so that the command depends on nothing's timing. The
controller itself is :class:`mp_pursuit.pursuer.Pursuer`; this node only converts.
"""

import dataclasses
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
from std_msgs.msg import Int32

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.nodes import ConfigurationError, float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario, ScenarioError
from mp_pursuit.pursuer import Command, Pursuer, PursuitConfig

CONFIG_PARAMETERS = ('odom_timeout', 'plan_timeout', 'track_timeout', 'handover',
                     'waypoint_tolerance')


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
        self.declare_parameter('wait_for_planner', False, ParameterDescriptor(
            description='With answer_odometry, answer only once the planner has finished the '
            'same step (planner/step_done): the full lockstep chain', read_only=True))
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
        self.pursuer = Pursuer(self.spec, sc.boundary, sc.obstacles, PursuitConfig(
            control_period=1.0 / self.get_parameter('control_rate').value,
            **{name: self.get_parameter(name).value for name in CONFIG_PARAMETERS}))
        self._odom: Optional[tuple[float, object]] = None
        self._odom_wall = -math.inf
        self._stopped_reason = ''
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)

        self._cmd_pub = self.create_publisher(Twist, names.CMD_VEL, qos.COMMAND)
        self._point_pub = self.create_publisher(PointStamped, names.INTERCEPT_POINT,
                                                qos.LATCHED_STATE)
        self._path_pub = self.create_publisher(Path, names.INTERCEPT_PATH, qos.LATCHED_STATE)
        self.gate = None
        answer = self.get_parameter('answer_odometry').value
        if answer and self.get_parameter('wait_for_planner').value:
            self.gate = StepGate(
                self, names.system_topic(self.get_namespace(), names.PLANNER_STEP_DONE), None,
                self._on_step)
        counted = counted_by(self.gate)
        self.create_subscription(Odometry, names.ODOM, counted(self._on_odom),
                                 qos.SENSOR_STREAM)
        self.create_subscription(Path, names.PLAN, counted(self._on_plan), qos.LATCHED_STATE)
        self.create_subscription(Int32, names.TARGET, counted(self._on_target),
                                 qos.LATCHED_STATE)
        self.create_subscription(
            Odometry, names.system_topic(self.get_namespace(), names.TRACKS_CONFIRMED),
            counted(self._on_track), qos.SENSOR_STREAM)
        # The other robots are obstacles too: their platforms, from their odometry.
        for j, other in enumerate(sc.pursuers):
            if j != index:
                self.create_subscription(
                    Odometry, names.system_topic(self.get_namespace(),
                                                 names.pursuer_topic(j, names.ODOM)),
                    counted(partial(self._on_other, j, other.platform_radius)),
                    qos.SENSOR_STREAM)
        if not answer:
            self.create_timer(self.pursuer.config.control_period, self._on_control)
            # Answering odometry, no odometry means no step: the sim holds the robot, and a
            # command of the watchdog's own would count as the answer to a step.
            self.create_timer(0.1, self._on_watchdog, clock=self._wall)
        self.get_logger().info(f'pursuer_{index}: v_max {self.spec.v_max:g} m/s, w_max '
                               f'{self.spec.w_max:g} rad/s')

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'handover' and p.value > 1.0 and p.value > 4 * self.spec.turn_radius:
                return SetParametersResult(successful=False,
                                           reason='handover beyond 4 turn radii')
        changes = {p.name: p.value for p in params if p.name in CONFIG_PARAMETERS}
        if changes and hasattr(self, 'pursuer'):
            self.pursuer.config = dataclasses.replace(self.pursuer.config, **changes)
        return SetParametersResult(successful=True)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = cv.state_from_odometry(msg)
        self._odom_wall = self._wall.now().nanoseconds * 1e-9
        if self.get_parameter('answer_odometry').value and self.gate is None:
            self._on_control()

    def _on_step(self, t: float) -> None:
        if self._odom is not None and abs(self._odom[0] - t) < 1e-6:
            self._control(t)

    def _on_other(self, j: int, radius: float, msg: Odometry) -> None:
        _, s = cv.state_from_odometry(msg)
        self.pursuer.set_other(j, s.x, s.y, radius)

    def _on_plan(self, msg: Path) -> None:
        self.pursuer.set_plan(*cv.path_from_msg(msg))

    def _on_target(self, msg: Int32) -> None:
        if msg.data != self.pursuer.target:
            self.get_logger().info(f'target: {"none" if msg.data < 0 else msg.data}')
        self.pursuer.target = msg.data

    def _on_track(self, msg: Odometry) -> None:
        self.pursuer.set_track(cv.track_from_msg(msg))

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
        if self._odom is not None:
            self._control(max(self._now(), self._odom[0]))

    def _control(self, now: float) -> None:
        stamp, s = self._odom
        cmd: Command = self.pursuer.command(now, stamp, s)
        if cmd.stopped:
            self._stop(cmd.stopped)
            return
        if cmd.intercept is not None:
            x, y, path = cmd.intercept
            self._point_pub.publish(_point(now, x, y))
            self._path_pub.publish(cv.path_to_msg(now, path))
        if cmd.warning:
            self.get_logger().warn(cmd.warning, throttle_duration_sec=5.0)
        self._stopped_reason = ''
        self._cmd_pub.publish(cv.twist_to_msg(cmd.v, cmd.w))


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
