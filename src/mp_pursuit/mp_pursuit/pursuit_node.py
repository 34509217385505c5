"""The ``pursuit`` node (one per pursuer, in its namespace): from plans and tracks to cmd_vel.

Assigned a target (``target`` >= 0), it intercepts that track on the minimal-time path
(re-solved every step), going around obstacles (a visibility-graph route) when the straight
part would cross one, and tracks it once close. Otherwise it follows its ``plan``. A
watchdog stops the robot (zero ``cmd_vel``) when its odometry, plan or track is stale.
With ``answer_odometry`` it answers each odometry message with one command, which the
simulator's lockstep mode waits for; with ``wait_for_planner`` as well, it answers once the
planner has finished that step, so that the command depends on nothing's timing. Running
free, it commands on its timer and at once on a new plan or target. The
stage is :mod:`mp_pursuit.stage` bound to its topics by :mod:`mp_pursuit.ports`, its
parameters :class:`~mp_pursuit.pursuer.PursuitConfig`'s; this node only converts.
"""

import math
import sys
from typing import Optional

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mp_msgs_py import conversions as cv, names
from mp_msgs_py.config import ConfigError
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.nodes import ConfigurationError, int_range, keep_clock, run
from mp_msgs_py.parameters import declare_config
from mp_msgs_py.ports import connect
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario, ScenarioError
from mp_pursuit.ports import PursuitPorts, resolve
from mp_pursuit.pursuer import PursuitConfig


class PursuitNode(Node):
    """Turns this pursuer's assignment, plan and the tracks into velocity commands."""

    def __init__(self, **kwargs):
        super().__init__('pursuit', **kwargs)
        keep_clock(self)
        self.declare_parameter('scenario', DEFAULT_SCENARIO, ParameterDescriptor(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('pursuer', -1, ParameterDescriptor(
            description='Index of this pursuer; -1 takes it from the namespace pursuer_<i>',
            integer_range=int_range(-1, 1000),
            read_only=True))
        self.declare_parameter('answer_odometry', False, ParameterDescriptor(
            description='Answer each odometry message with one command (lockstep)',
            read_only=True))
        self.declare_parameter('wait_for_planner', False, ParameterDescriptor(
            description='With answer_odometry, answer only once the planner has finished the '
            'same step (planner/step_done): the full lockstep chain', read_only=True))
        config = declare_config(self, PursuitConfig, self._on_config, self._check_handover)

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
        self._check_handover(config)
        self.ports = PursuitPorts(sc, index, config)
        self.pursuer = self.ports.stage.pursuer
        self._odom_wall = -math.inf
        self._stopped_reason = ''
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)

        self.gate = None
        answer = self.get_parameter('answer_odometry').value
        if answer and self.get_parameter('wait_for_planner').value:
            self.gate = StepGate(
                self, names.system_topic(self.get_namespace(), names.PLANNER_STEP_DONE), None,
                self._on_step)
        self._answer = answer and self.gate is None
        self._free = not answer
        self._decisions = {names.pursuer_topic(index, names.PLAN),
                           names.pursuer_topic(index, names.TARGET)}
        ns = self.get_namespace()
        self._io = connect(self, self.ports, counted_by(self.gate),
                             lambda topic: resolve(ns, topic), self._on_taken)
        if not answer:
            self.create_timer(self.pursuer.period, self._on_control)
            # Answering odometry, no odometry means no step: the sim holds the robot, and a
            # command of the watchdog's own would count as the answer to a step.
            self.create_timer(0.1, self._on_watchdog, clock=self._wall)
        self.get_logger().info(f'pursuer_{index}: v_max {self.spec.v_max:g} m/s, w_max '
                               f'{self.spec.w_max:g} rad/s')

    def _check_handover(self, config: PursuitConfig) -> None:
        if config.handover > 1.0 and config.handover > 4 * self.spec.turn_radius:
            raise ConfigError('handover', f'{config.handover:g} m is beyond 4 turn radii '
                              f'({4 * self.spec.turn_radius:g} m)')

    def _on_config(self, config: PursuitConfig) -> None:
        self.ports.stage.config = config

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_taken(self, topic: str) -> None:
        if topic in self._decisions and self._free:
            # Running free: a new plan or target is acted on now, not at the next tick.
            self._on_control()
            return
        if topic != self.ports.odom_topic:
            return
        self._odom_wall = self._wall.now().nanoseconds * 1e-9
        stamp = self.ports.odom_stamp
        if self._answer and stamp is not None:  # (None: refused, and none taken before)
            # The answer to this odometry's step, at its stamp, whatever the node's clock
            # says (a node run by hand off /clock would give wall time).
            self._control(stamp)

    def _on_step(self, t: float) -> None:
        stamp = self.ports.odom_stamp
        if stamp is not None and abs(stamp - t) < 1e-6:
            self._control(t)

    def _on_watchdog(self) -> None:
        wall = self._wall.now().nanoseconds * 1e-9
        if self.ports.odom_stamp is not None and wall - self._odom_wall > max(
                1.0, self.pursuer.config.odom_timeout):
            self._stop('no odometry')

    def _on_control(self) -> None:
        stamp = self.ports.odom_stamp
        if stamp is not None:
            self._control(max(self._now(), stamp))

    def _stop(self, reason: str) -> None:
        self._io.publish([(self.ports.cmd_topic, cv.twist_to_msg(0.0, 0.0))])
        if reason != self._stopped_reason:
            self.get_logger().warn(f'stopping: {reason}', throttle_duration_sec=2.0)
        self._stopped_reason = reason

    def _control(self, now: float) -> None:
        self._io.publish(self.ports.step(now))
        cmd = self.ports.last
        if cmd is None:
            return
        if cmd.stopped:
            if cmd.stopped != self._stopped_reason:
                self.get_logger().warn(f'stopping: {cmd.stopped}', throttle_duration_sec=2.0)
            self._stopped_reason = cmd.stopped
            return
        if cmd.warning:
            self.get_logger().warn(cmd.warning, throttle_duration_sec=5.0)
        self._stopped_reason = ''


def main(args: Optional[list[str]] = None) -> int:
    """Run one pursuit node until Ctrl-C."""
    return run(PursuitNode, 'pursuit', args)


if __name__ == '__main__':
    sys.exit(main())
