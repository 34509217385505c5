"""The ``sim`` node: steps the world, serves ``/clock`` and publishes what robots sense.

Runs on the wall clock (it *is* the clock of everyone else): free-running at
``real_time_factor`` (0 = as fast as possible) or, with ``lockstep``, one step after every
pursuit controller has answered the last odometry (or ``lockstep_timeout`` wall seconds have
passed, which is counted and reported). Each step's messages end with ``sim/step_done``, the
start of the lockstep chain (see :mod:`mp_msgs_py.lockstep`). When it records
(``wait_for_subscribers``) it keeps within a few steps of the recorder's progress.
"""

from functools import partial
import math
import sys
import time
from typing import Optional

from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.lockstep import step_done
from mp_msgs_py.markers import robots_markers, world_markers
from mp_msgs_py.nodes import float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_sim.world import StepEvents, World

STAGE_SETTLE = 2.0
"""Wall seconds the graph must stay complete and unchanged before the first step."""
FLOW_STEPS = 20
"""Steps the sim may run ahead of the recorder (writers keep the last 100 messages)."""
FLOW_TIMEOUT = 5.0
"""Wall seconds to wait for a recorder that does not catch up (counted, reported)."""
RENOTICE = 1.0
"""Wall seconds without every answer after which a step's notice is repeated."""


class SimNode(Node):
    """Publishes the world's ground truth, sensing and clock; integrates ``cmd_vel``."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.declare_parameter('scenario', DEFAULT_SCENARIO, ParameterDescriptor(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('real_time_factor', 1.0, ParameterDescriptor(
            description='Simulated seconds per wall second; 0 runs as fast as possible',
            floating_point_range=float_range(0.0, 1000.0)))
        self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='Advance a step only after every controller answered the last one'))
        self.declare_parameter('lockstep_timeout', 2.0, ParameterDescriptor(
            description='Wall seconds to wait for controllers in lockstep before stepping',
            floating_point_range=float_range(0.001, 60.0)))
        self.declare_parameter('expected_controllers', 0, ParameterDescriptor(
            description='In lockstep, controllers (cmd_vel publishers) to wait for at start',
            integer_range=int_range(0, 1000)))
        self.declare_parameter('wait_for_stages', False, ParameterDescriptor(
            description='Hold the first step until the lockstep stages after the sim (the '
            'tracker/step_done and planner/step_done publishers) are there', read_only=True))
        self.declare_parameter('wait_for_subscribers', False, ParameterDescriptor(
            description='Hold the first step until every topic of the sim has a subscriber '
            '(a recorder), and keep within a few steps of the recorder (recorder/progress), '
            'so that a bag misses nothing', read_only=True))
        self.declare_parameter('start_timeout', 10.0, ParameterDescriptor(
            description='Wall seconds to hold the first step for controllers and subscribers',
            floating_point_range=float_range(0.0, 600.0), read_only=True))
        self.declare_parameter('cmd_timeout', 0.5, ParameterDescriptor(
            description='Sim seconds after which a cmd_vel that stopped arriving counts as zero',
            floating_point_range=float_range(0.0, 60.0)))
        self.declare_parameter('marker_rate', 5.0, ParameterDescriptor(
            description='Marker updates per simulated second (0 disables them)',
            floating_point_range=float_range(0.0, 100.0)))
        self.declare_parameter('exit_at_end', True, ParameterDescriptor(
            description='Stop the node when the scenario duration has been simulated',
            read_only=True))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        scenario = load_scenario(self.get_parameter('scenario').value)
        self.world = World(scenario)
        n = len(scenario.pursuers)
        self.done = False
        self._cmd = [(0.0, 0.0, -math.inf)] * n  # (v, w, sim time received)
        self._awaiting: set[int] = set()
        self._await_since = 0.0
        self.lockstep_timeouts = 0
        self._rejected = 0
        self._next_marker = 0.0
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall_start: Optional[float] = None
        self._steps_at_start = 0
        self._started = False
        self._created = self._now()

        self._clock_pub = self.create_publisher(ClockMsg, names.CLOCK, qos.CLOCK)
        self._odom_pubs = [self.create_publisher(Odometry, names.pursuer_topic(i, names.ODOM),
                                                 qos.SENSOR_STREAM) for i in range(n)]
        self._det_pubs = [self.create_publisher(
            PoseWithCovarianceStamped, names.pursuer_topic(i, names.DETECTIONS),
            qos.SENSOR_STREAM) for i in range(n)]
        self._capture_pubs = [self.create_publisher(
            Odometry, names.pursuer_topic(i, names.CAPTURES), qos.EVENTS) for i in range(n)]
        self._collision_pubs = [self.create_publisher(
            PointStamped, names.pursuer_topic(i, names.COLLISIONS), qos.EVENTS)
            for i in range(n)]
        self._truth_pub = self.create_publisher(Odometry, names.GROUND_TRUTH_TARGETS,
                                                qos.SENSOR_STREAM)
        self._exit_pub = self.create_publisher(Odometry, names.TARGET_EXITS, qos.EVENTS)
        self._world_pub = self.create_publisher(MarkerArray, names.WORLD_MARKERS,
                                                qos.LATCHED_STATE)
        self._marker_pub = self.create_publisher(MarkerArray, names.SIM_MARKERS,
                                                 qos.SENSOR_STREAM)
        self._done_pub = self.create_publisher(Header, names.SIM_STEP_DONE, qos.LOCKSTEP)
        # Only to see, before the start, that the later stages of the chain are matched.
        self._stage_probes = [self.create_subscription(Header, topic, lambda _: None,
                                                       qos.LOCKSTEP)
                              for topic in (names.TRACKER_STEP_DONE, names.PLANNER_STEP_DONE)]
        self._stages_seen = 0.0  # since when the graph has been complete and unchanged
        self._graph_seen: tuple = ()
        self._recording = self.get_parameter('wait_for_subscribers').value  # read-only
        self._recorded_steps = -1  # the last step the recorder wrote
        self._flow_since: Optional[float] = None
        self.flow_timeouts = 0
        self._progress_sub = self.create_subscription(
            Header, names.RECORDER_PROGRESS, self._on_recorder_progress, qos.LOCKSTEP)
        self._noticed = 0.0
        self._cmd_subs = [self.create_subscription(
            Twist, names.pursuer_topic(i, names.CMD_VEL), partial(self._on_cmd_vel, i),
            qos.COMMAND) for i in range(n)]
        self._all_pubs = [self._clock_pub, self._truth_pub, self._exit_pub, self._world_pub,
                          self._marker_pub, *self._odom_pubs, *self._det_pubs,
                          *self._capture_pubs, *self._collision_pubs]
        self._timer = self.create_timer(self._tick_period(), self._on_tick, clock=self._wall)

        self._world_pub.publish(world_markers(0.0, scenario.boundary, scenario.obstacles))
        self.get_logger().info(
            f'scenario {scenario.name!r} ({scenario.source}): {n} pursuers, '
            f'{len(self.world.evaders)} targets, {scenario.duration:g} s at step '
            f'{scenario.step:g} s, real_time_factor {self._rtf():g}'
            f'{", lockstep" if self._lockstep() else ""}')

    def _rtf(self) -> float:
        return self.get_parameter('real_time_factor').value

    def _lockstep(self) -> bool:
        return self.get_parameter('lockstep').value

    def _tick_period(self) -> float:
        # In lockstep the answers themselves trigger steps; the tick only paces and times out.
        rtf = self._rtf()
        if rtf > 0.0:
            return min(self.world.dt / rtf, 0.01)
        return 0.01 if self._lockstep() else 0.0

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'use_sim_time' and p.value:
                return SetParametersResult(
                    successful=False, reason='sim is the clock source: use_sim_time must be false')
        for p in params:
            if p.name in ('real_time_factor', 'lockstep'):
                # Re-anchor the pacing and the tick at the next tick.
                self._wall_start = None
        return SetParametersResult(successful=True)

    def _on_cmd_vel(self, index: int, msg: Twist) -> None:
        v, w = cv.twist_from_msg(msg)
        if not (math.isfinite(v) and math.isfinite(w)):
            self._rejected += 1
            self.get_logger().warn(
                f'pursuer_{index}: rejected cmd_vel with non-finite values (v={v}, w={w}); '
                f'{self._rejected} rejected so far', throttle_duration_sec=1.0)
            return
        self._cmd[index] = (v, w, self.world.t)
        if index in self._awaiting:
            self._awaiting.discard(index)
            if not self._awaiting and self._started and not self.done:
                self._step_while_ready()

    def _on_tick(self) -> None:
        if self.done:
            return
        now = self._now()
        if self._wall_start is None:
            self._wall_start, self._steps_at_start = now, self.world.steps
            self._timer.timer_period_ns = int(self._tick_period() * 1e9)
        if not self._started and not self._may_start(now):
            return
        self._step_while_ready()

    def _now(self) -> float:
        return self._wall.now().nanoseconds * 1e-9

    def _may_start(self, now: float) -> bool:
        """Hold the first step until controllers and subscribers are there, or time is up."""
        missing = []
        expected = self.get_parameter('expected_controllers').value
        if len(self._controllers()) < expected:
            missing.append(f'{expected - len(self._controllers())} of {expected} controllers')
        if self.get_parameter('wait_for_stages').value:
            absent = [p.topic_name for p in self._stage_probes if p.get_publisher_count() == 0]
            odom = [p.get_subscription_count() for p in self._odom_pubs]
            graph = (tuple(p.get_subscription_count() for p in self._all_pubs),
                     tuple(p.get_publisher_count() for p in self._stage_probes),
                     len(self._controllers()))
            if absent or self._done_pub.get_subscription_count() == 0:
                missing.append(f'lockstep stages ({", ".join(absent) or names.SIM_STEP_DONE})')
            elif len(set(odom)) > 1:
                # Every stage listens to every pursuer's odometry: some are still joining.
                missing.append(f'the same subscribers on every odom topic (now {odom})')
            if missing or graph != self._graph_seen:
                self._graph_seen, self._stages_seen = graph, now
            if now - self._stages_seen < STAGE_SETTLE:
                # A lost first notice or odometry would stall the chain: let discovery end.
                missing.append(f'the graph to stay unchanged for {STAGE_SETTLE:g} s')
        if self._recording:
            idle = [p.topic_name for p in self._all_pubs if p.get_subscription_count() == 0]
            if idle:
                missing.append(f'subscribers on {len(idle)} topics (first: {idle[0]})')
        if missing and now - self._created < self.get_parameter('start_timeout').value:
            return False
        if missing:
            self.get_logger().warn(f'starting without {" and ".join(missing)}: start_timeout '
                                   'passed')
        self._started = True
        self._wall_start, self._steps_at_start = now, self.world.steps
        # The state at t = 0, once everyone listens: controllers answer it in lockstep.
        self._publish_state(StepEvents(self.world.t))
        if self._lockstep():
            self._awaiting, self._await_since = self._controllers(), now
        return True

    def _step_while_ready(self) -> None:
        """Step as far as pacing and lockstep allow, for at most 20 ms of wall time."""
        budget_end = time.monotonic() + 0.02
        while not self.done and time.monotonic() < budget_end:
            now = self._now()
            if self._lockstep() and self._awaiting:
                if now - self._await_since < self.get_parameter('lockstep_timeout').value:
                    if now - self._noticed > RENOTICE:
                        # Say it again: a stage may have missed a notice while discovering
                        # another (volatile topics); stages that ran the step pass it on.
                        self._noticed = now
                        self._done_pub.publish(step_done(self.world.t))
                    return
                self.lockstep_timeouts += 1
                self.get_logger().warn(
                    f'lockstep: no answer from pursuers {sorted(self._awaiting)} within the '
                    f'timeout ({self.lockstep_timeouts} timeouts so far)',
                    throttle_duration_sec=2.0)
                self._awaiting.clear()
            if self._behind_recorder(now):
                return
            if self.world.finished:
                # Only now: in lockstep every stage has finished the last step, too.
                self._finish()
                return
            if self._rtf() > 0.0 and not self._due(now):
                return
            self._advance()

    def _on_recorder_progress(self, msg: Header) -> None:
        steps = round(cv.time_from_msg(msg.stamp) / self.world.dt)
        self._recorded_steps = max(self._recorded_steps, steps)

    def _behind_recorder(self, now: float) -> bool:
        """Return whether to wait for the recorder, more than FLOW_STEPS steps behind.

        Writers keep only their last messages (KEEP_LAST): running further ahead of a
        recorder than that would lose messages from the bag. At the end, the recorder must
        have written the last step.
        """
        if not self._recording or \
                self._progress_sub.get_publisher_count() == 0:
            return False
        limit = 0 if self.world.finished else FLOW_STEPS
        if self.world.steps - self._recorded_steps <= limit:
            self._flow_since = None
            return False
        if self._flow_since is None:
            self._flow_since = now
        if now - self._flow_since < FLOW_TIMEOUT:
            return True
        self.flow_timeouts += 1
        self.get_logger().warn(
            f'the recorder is {self.world.steps - self._recorded_steps} steps behind after '
            f'{FLOW_TIMEOUT:g} s ({self.flow_timeouts} times so far): going on',
            throttle_duration_sec=5.0)
        self._flow_since = None
        self._recorded_steps = self.world.steps
        return False

    def _due(self, now: float) -> bool:
        target = (now - self._wall_start) * self._rtf() / self.world.dt
        return self.world.steps - self._steps_at_start < target

    def _advance(self) -> None:
        w = self.world
        timeout = self.get_parameter('cmd_timeout').value
        v = [c[0] if w.t - c[2] <= timeout else 0.0 for c in self._cmd]
        om = [c[1] if w.t - c[2] <= timeout else 0.0 for c in self._cmd]
        events = w.step(v, om)
        self._publish_state(events)
        if self._lockstep():
            self._awaiting = self._controllers()
            self._await_since = self._now()

    def _controllers(self) -> set[int]:
        return {i for i, sub in enumerate(self._cmd_subs) if sub.get_publisher_count() > 0}

    def _publish_state(self, ev: StepEvents) -> None:
        w, t = self.world, ev.t
        self._clock_pub.publish(cv.clock_msg(t))
        states = w.pursuer_states()
        for i, s in enumerate(states):
            self._odom_pubs[i].publish(cv.odometry_from_state(s, t, names.pursuer_base_frame(i)))
        targets = w.target_states()
        for target in targets:
            self._truth_pub.publish(cv.target_to_msg(target))
        for d in ev.detections:
            self._det_pubs[d.detection.sensor].publish(cv.detection_to_msg(d.detection))
        for target in ev.exits:
            self._exit_pub.publish(cv.target_to_msg(target))
            self.get_logger().info(f'target_{target.target_id} left S at t={target.stamp:.2f} s')
        for cap, target in ev.captures:
            self._capture_pubs[cap.pursuer].publish(cv.capture_to_msg(cap, target))
            self.get_logger().info(f'target_{cap.target_id} captured by pursuer_{cap.pursuer} '
                                   f'at t={cap.stamp:.2f} s')
        for col in ev.collisions:
            self._collision_pubs[col.pursuer].publish(cv.collision_to_msg(col))
            self.get_logger().warn(f'pursuer_{col.pursuer} collided with {col.other} at '
                                   f'({col.x:.2f}, {col.y:.2f}), t={col.stamp:.2f} s: stopped')
        for tid in ev.entered:
            self.get_logger().info(f'target_{tid} entered S at t={t:.2f} s')
        rate = self.get_parameter('marker_rate').value
        if rate > 0.0 and t >= self._next_marker - 1e-9:
            self._next_marker = t + 1.0 / rate
            sc = w.scenario
            self._marker_pub.publish(robots_markers(
                t, states, [p.sensor_radius for p in sc.pursuers],
                [p.platform_side for p in sc.pursuers], targets, lifetime=2.0 / rate))
        # Last: everything of this step has been published (the lockstep chain starts here).
        self._done_pub.publish(step_done(t))
        self._noticed = self._now()

    def _finish(self) -> None:
        w = self.world
        self.done = True
        self.get_logger().info(
            f'finished: t={w.t:.2f} s, {len(w.evaders)} targets, {len(w.captured)} captured, '
            f'{len(w.exited)} left S, {self.lockstep_timeouts} lockstep timeouts, '
            f'{self.flow_timeouts} waits for the recorder timed out, '
            f'{self._rejected} cmd_vel rejected')


def main(args: Optional[list[str]] = None) -> int:
    """Run the ``sim`` node until the scenario ends (or Ctrl-C)."""
    return run(SimNode, 'sim', args,
               done=lambda n: n.done and n.get_parameter('exit_at_end').value)


if __name__ == '__main__':
    sys.exit(main())
