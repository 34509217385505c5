"""The ``sim`` node: steps the world, serves ``/clock`` and publishes what robots sense.

The sim stage (:mod:`mp_sim.stage`) bound to its topics (:mod:`mp_sim.ports`), on the wall
clock (it *is* the clock of everyone else): free-running at ``real_time_factor`` (0 = as
fast as possible) or, with ``lockstep``, one step after every pursuit controller has
answered the last odometry (:class:`mp_msgs_py.lockstep.StepMaster`: a notice nobody
answered is repeated, and after ``lockstep_timeout`` wall seconds the sim steps anyway,
counted and reported). Each step's messages end with ``sim/step_done``, the start of the
lockstep chain. When it records (``wait_for_subscribers``) it keeps within a few steps of
the recorder's progress.
"""

from collections import Counter
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from mp_msgs_py import conversions as cv, names, qos, startup
from mp_msgs_py.config import ConfigError, param, StageConfig
from mp_msgs_py.lockstep import notice_subscription, StepMaster
from mp_msgs_py.markers import robots_markers, world_markers
from mp_msgs_py.nodes import ConfigurationError, run
from mp_msgs_py.parameters import declare_config
from mp_msgs_py.ports import connect
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_sim.ports import SimPorts
from mp_sim.stage import SimConfig

STAGE_SETTLE = 2.0
"""Wall seconds the graph must stay complete and unchanged before the first step, unless
the nodes' reports show every endpoint matched (a node on the run's topics that does not
report: a relay, a tool listening in)."""
READY_SETTLE = 0.25
"""The same, once every node of the run has reported all its endpoints matched
(:mod:`mp_msgs_py.startup`): a few of their reporting periods."""
RECORDER_LOOK = 0.1
"""Wall seconds between looks, before the first step, at which topics the recorder reads."""
FLOW_STEPS = 20
"""Steps the sim may run ahead of the recorder (writers keep the last 100 messages)."""
FLOW_TIMEOUT = 5.0
"""Wall seconds to wait for a recorder that does not catch up (counted, reported)."""
CLOCK_SOURCE = 'sim is the clock source: use_sim_time must be false'
"""Why the sim refuses sim time, at start and as a change: it publishes /clock, so a
sim-time clock would wait on itself."""


@dataclass(frozen=True)
class SimNodeConfig(StageConfig):
    """How the ``sim`` node paces and synchronises the run (its transport, not the world)."""

    real_time_factor: float = param(
        0.0, 'Simulated seconds per wall second; 0 runs as fast as possible (in lockstep: as '
        'fast as the chain answers)', low=0.0, high=1000.0, read_only=False)
    # Read-only, as every stage's: a sim that left lockstep mid-run would step on without
    # the stages, which go on waiting on its notices (the run no longer the lockstep one).
    lockstep: bool = param(False, 'Advance a step only after every controller answered the '
                           'last one')
    lockstep_timeout: float = param(
        5.0, 'Wall seconds to wait for the controllers in lockstep before stepping anyway '
        '(counted as a lockstep timeout)', unit='s', low=0.001, high=600.0, read_only=False)
    expected_controllers: int = param(
        0, 'In lockstep, controllers (cmd_vel publishers) to wait for at start', low=0,
        high=1000)
    wait_for_stages: bool = param(
        False, 'Hold the first step until the lockstep stages after the sim (the '
        'tracker/step_done and planner/step_done publishers) are there and, as every node on '
        "the run's topics reports on startup/matches, all endpoints have matched (else until "
        'the graph stays unchanged for 2 s)')
    wait_for_subscribers: bool = param(
        False, 'Hold the first step until every topic of the sim has a subscriber (a '
        'recorder), every cmd_vel one besides the sim, and the recorder (the publisher of '
        'recorder/progress) reads every topic of the run that has a publisher; then keep '
        'within a few steps of the recorder, so that a bag misses nothing')
    start_timeout: float = param(
        120.0, 'Wall seconds to hold the first step for controllers, stages and subscribers '
        '(it waits only as long as they take to appear), and then at most to wait for the '
        'answers to it (the stages warm up on it), if longer than lockstep_timeout',
        unit='s', low=0.0, high=3600.0)
    marker_rate: float = param(5.0, 'Marker updates per simulated second (0 disables them)',
                               unit='Hz', low=0.0, high=100.0, read_only=False)
    exit_at_end: bool = param(True, 'Stop the node when the scenario duration has been '
                              'simulated')
    status_file: str = param('', 'At the end, write how the run went here (JSON: lockstep '
                             'timeouts with their steps, recorder waits timed out, cmd_vel '
                             'refused): what the launcher reports a degraded run by; empty: '
                             'none')


class SimNode(Node):
    """Publishes the world's ground truth, sensing and clock; integrates ``cmd_vel``."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        # Refused here as a change is by _on_set_parameters: rclpy has applied the start value
        # before any callback can see it.
        if self.get_parameter('use_sim_time').value:
            raise ConfigurationError(f'use_sim_time: {CLOCK_SOURCE}')
        self.declare_parameter('scenario', DEFAULT_SCENARIO, ParameterDescriptor(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        stage_config = declare_config(self, SimConfig, self._on_stage_config)
        self.cfg = declare_config(self, SimNodeConfig, self._on_node_config)
        if self.cfg.status_file:  # refused now, not after the whole run
            folder = Path(self.cfg.status_file).absolute().parent
            if not (folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)):
                raise ConfigError('status_file', f'{folder} is not a folder this node can '
                                  'write in')

        scenario = load_scenario(self.get_parameter('scenario').value)
        self.ports = SimPorts(scenario, stage_config)
        n = len(scenario.pursuers)
        self.done = False
        self._rejected_seen = 0
        self._next_marker = 0.0
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall_start: Optional[float] = None
        self._steps_at_start = 0
        self._started = False
        self._created = self._now()

        self._cmd_topics = {names.pursuer_topic(i, names.CMD_VEL): i for i in range(n)}
        self._io = connect(self, self.ports, on_taken=self._on_taken)
        self._cmd_subs = [self._io.subscriptions[t] for t in self._cmd_topics]
        self._world_pub = self.create_publisher(MarkerArray, names.WORLD_MARKERS,
                                                qos.LATCHED_STATE)
        self._marker_pub = self.create_publisher(MarkerArray, names.SIM_MARKERS,
                                                 qos.SENSOR_STREAM)
        self.master = StepMaster(self, names.SIM_STEP_DONE, self.cfg.lockstep_timeout,
                                 first_timeout=self.cfg.start_timeout)
        self._done_pub = self.master.publisher
        # Only to see, before the start, that the later stages of the chain are matched.
        self._stage_probes = [self.create_subscription(Header, topic, lambda _: None,
                                                       qos.LOCKSTEP, raw=True)
                              for topic in (names.TRACKER_STEP_DONE, names.PLANNER_STEP_DONE)]
        self._stages_seen = 0.0  # since when the graph has been complete and unchanged
        # The nodes' reports of whom their endpoints matched (by node), and the last look;
        # taken only as they are sent (volatile): a report latched by a node that has
        # stopped reporting could be about another sim.
        self._matches: dict[str, startup.Endpoints] = {}
        self._matches_version = 0
        self._matches_sub = self.create_subscription(
            DiagnosticStatus, names.STARTUP_MATCHES, self._on_matches, qos.FRESH_REPORTS)
        self._matches_looked = -math.inf
        self._unconfirmed: list[str] = ['no look yet']
        self._confirmed_since = math.inf  # since when the looks have found all matched
        self.reports_refused = 0
        # Its own, as the others': what an echo of the topic, or a bag, shows of the start.
        self._reporter = startup.MatchReporter(self)
        self._start_rule = ''
        self._graph_seen: tuple = ()
        self._recorded_steps = -1  # the last step the recorder wrote
        self._recorder_looked = -math.inf
        self._recorder_missing: list[str] = []
        self._flow_since: Optional[float] = None
        self.flow_timeouts = 0
        self._progress_sub = notice_subscription(self, names.RECORDER_PROGRESS,
                                                 self._on_recorder_progress)
        self._all_pubs = [*self._io.publishers.values(), self._world_pub, self._marker_pub]
        self._poses_pub = self._io.publishers[names.PURSUER_POSES]
        self._odom_pubs = [self._io.publishers[names.pursuer_topic(i, names.ODOM)]
                           for i in range(n)]
        self._timer = self.create_timer(self._tick_period(), self._on_tick, clock=self._wall)

        self._world_pub.publish(world_markers(0.0, scenario.boundary, scenario.obstacles))
        self.get_logger().info(
            f'scenario {scenario.name!r} ({scenario.source}): {n} pursuers, '
            f'{len(self.world.evaders)} targets, {scenario.duration:g} s at step '
            f'{scenario.step:g} s, real_time_factor {self.cfg.real_time_factor:g}'
            f'{", lockstep" if self.cfg.lockstep else ""}')

    @property
    def world(self):
        """The simulated world (ground truth)."""
        return self.ports.stage.world

    @property
    def lockstep_timeouts(self) -> int:
        """Steps taken without every controller's answer."""
        return self.master.timeouts

    @property
    def _rejected(self) -> int:
        return self.ports.rejected

    def _tick_period(self) -> float:
        # In lockstep the answers themselves trigger steps; the tick only paces and times out.
        rtf = self.cfg.real_time_factor
        if rtf > 0.0:
            return min(self.world.dt / rtf, 0.01)
        return 0.01 if self.cfg.lockstep else 0.0

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'use_sim_time' and p.value:
                return SetParametersResult(successful=False, reason=CLOCK_SOURCE)
        return SetParametersResult(successful=True)

    def _on_stage_config(self, config: SimConfig) -> None:
        self.ports.stage.config = config

    def _on_node_config(self, config: SimNodeConfig) -> None:
        self.cfg = config
        self.master.timeout = config.lockstep_timeout
        self._wall_start = None  # re-anchor the pacing and the tick at the next tick

    def _on_taken(self, topic: str) -> None:
        if self.ports.rejected != self._rejected_seen:
            self._rejected_seen = self.ports.rejected  # refused (connect logs it): no answer
            return
        i = self._cmd_topics[topic]
        if self.master.answered(i) and self._started and not self.done:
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
        expected = self.cfg.expected_controllers
        # (A graph query per topic: once a look, and only for a wait that reads it.)
        waits = self.cfg.wait_for_stages or self.cfg.wait_for_subscribers
        cmd_readers = self._cmd_readers() if waits else ()
        if len(self._controllers()) < expected:
            missing.append(f'{expected - len(self._controllers())} of {expected} controllers')
        if self.cfg.wait_for_stages:
            absent = [p.topic_name for p in self._stage_probes if p.get_publisher_count() == 0]
            odom = [p.get_subscription_count() for p in self._odom_pubs]
            # The planner, the pursuits and the recorder (if one records: its progress).
            readers = expected + 1 + (self._progress_sub.get_publisher_count() > 0)
            graph = (tuple(p.get_subscription_count() for p in self._all_pubs),
                     tuple(p.get_publisher_count() for p in self._stage_probes),
                     len(self._controllers()), cmd_readers, self._matches_version)
            if absent or self._done_pub.get_subscription_count() == 0:
                missing.append(f'lockstep stages ({", ".join(absent) or names.SIM_STEP_DONE})')
            elif len(set(odom)) > 1:
                # Each pursuit and the recorder read their pursuer's odometry: some still join.
                missing.append(f'the same subscribers on every odom topic (now {odom})')
            elif self._poses_pub.get_subscription_count() < readers:
                # The planner and every pursuit read the team's poses (lost: a stalled step).
                missing.append(f'{readers} subscribers on {names.PURSUER_POSES} (now '
                               f'{self._poses_pub.get_subscription_count()})')
            if missing or graph != self._graph_seen:
                self._graph_seen, self._stages_seen = graph, now
        if self.cfg.wait_for_subscribers:
            idle = [p.topic_name for p in self._all_pubs if p.get_subscription_count() == 0]
            # The commands too, that controllers publish from the first step on: a reader
            # (the recorder) besides the sim on each that has one, or the bag misses the
            # first ones (a recorder subscribes to a topic once it has a publisher).
            idle += [s.topic_name for s, n in zip(self._cmd_subs, cmd_readers)
                     if n < 2 and s.get_publisher_count() > 0]
            if idle:
                missing.append(f'subscribers on {len(idle)} topics (first: {idle[0]})')
            else:
                unread = self._unrecorded(now)
                if unread:
                    missing.append(f'the recorder on {len(unread)} topics of the run (first: '
                                   f'{unread[0]})')
        if self.cfg.wait_for_stages:
            # A lost first notice or odometry would stall the chain: let discovery end, which
            # the nodes' reports of their matched endpoints tell, else a while of no change.
            self._settle(now, missing)
        if missing and now - self._created < self.cfg.start_timeout:
            return False
        if missing:
            self.get_logger().warn(f'starting without {" and ".join(missing)}: start_timeout '
                                   'passed')
        elif self.cfg.wait_for_stages:
            self.get_logger().info(f'starting after {now - self._created:.2f} s: '
                                   f'{self._start_rule}')
        self._started = True
        self._reporter.stop()
        self._wall_start, self._steps_at_start = now, self.world.steps
        # The state at t = 0, once everyone listens: controllers answer it in lockstep.
        self._publish_state(self.ports.start())
        return True

    def _settle(self, now: float, missing: list[str]) -> None:
        """Add to ``missing`` the settle the start still needs (the stages' part of it).

        Once everything else is there: READY_SETTLE of an unchanged graph and reports that
        show every endpoint matched, confirmed by a look made at the start itself, else
        STAGE_SETTLE of an unchanged graph.
        """
        unconfirmed = missing or self._unmatched(now)
        if unconfirmed:
            self._confirmed_since = math.inf
        elif self._confirmed_since == math.inf:
            self._confirmed_since = now
        settled = now - self._stages_seen >= STAGE_SETTLE  # the older rule's time is up
        ready = not unconfirmed and (
            settled or now - max(self._stages_seen, self._confirmed_since) >= READY_SETTLE)
        if ready:
            # On a look made now, not one up to RECORDER_LOOK old (a reader that came since).
            unconfirmed = self._unmatched(now, fresh=True)
            if unconfirmed:
                ready, self._confirmed_since = False, math.inf
        if not (ready or settled):
            settle = STAGE_SETTLE if unconfirmed else READY_SETTLE
            missing.append(f'the graph to stay unchanged for {settle:g} s')
        self._start_rule = (
            f'every endpoint of the {len(self._matches) + 1} nodes matched, as they reported'
            if ready else f'the graph unchanged for {STAGE_SETTLE:g} s, without the reports '
            f'that every endpoint matched ({"; ".join(unconfirmed[:3])})')

    def _on_matches(self, msg: DiagnosticStatus) -> None:
        try:
            name, table = startup.report_from_msg(msg, names.run_namespace(
                self.get_namespace()))
        except ValueError as exc:
            self.reports_refused += 1
            self.get_logger().warn(f'{names.STARTUP_MATCHES}: report ignored: {exc}',
                                   throttle_duration_sec=5.0)
            return
        # (Its own report too comes back: its live endpoints stand for it.)
        if name != self.get_fully_qualified_name() and self._matches.get(name) != table:
            self._matches[name] = table
            self._matches_version += 1

    def _unmatched(self, now: float, fresh: bool = False) -> list[str]:
        """Return why the reports do not show every endpoint of the run matched (empty: they do).

        Every node with an endpoint on a topic of the reports (or of the sim's own) must
        have reported, the reports must hold as many endpoints on each topic as the graph
        (none newer than a report: the recorder subscribes as it discovers), and all must
        have matched their peers (:func:`startup.unmatched`). Graph queries per topic:
        looked at every RECORDER_LOOK s at most, unless ``fresh``.
        """
        if not fresh and now - self._matches_looked < RECORDER_LOOK:
            return self._unconfirmed
        self._matches_looked = now
        reports = {**self._matches, self.get_fully_qualified_name(): startup.endpoints(self)}
        present = set()
        lag = []
        reported = startup.endpoint_counts(reports)
        for topic in sorted({topic for table in reports.values() for _, topic in table}):
            try:
                found = ((startup.WRITER, self.get_publishers_info_by_topic(topic)),
                         (startup.READER, self.get_subscriptions_info_by_topic(topic)))
            except ValueError as exc:  # (reports are checked: a name rcl refuses still)
                self._unconfirmed = [f'the graph of {topic!r}: {exc}']
                return self._unconfirmed
            for kind, infos in found:
                present.update(startup.node_name(i.node_namespace, i.node_name) for i in infos)
                if len(infos) != reported[kind, topic]:
                    lag.append(f'{kind}s on {topic}: {len(infos)} on the graph, '
                               f'{reported[kind, topic]} reported')
        silent = sorted(present - reports.keys())
        self._unconfirmed = [f'no report from {", ".join(silent)}'] if silent else \
            lag + startup.unmatched(reports)
        return self._unconfirmed

    def _step_while_ready(self) -> None:
        """Step as far as pacing and lockstep allow, for at most 20 ms of wall time."""
        budget_end = time.monotonic() + 0.02
        while not self.done and time.monotonic() < budget_end:
            now = self._now()
            if self.cfg.lockstep and not self.master.ready(now):
                return
            if self.master.late:
                self.get_logger().warn(
                    f'lockstep: no answer from pursuers {self.master.late} within the '
                    f'timeout ({self.master.timeouts} timeouts so far)',
                    throttle_duration_sec=2.0)
                self.master.late = []
            if self._behind_recorder(now):
                return
            if self.world.finished:
                # Only now: in lockstep every stage has finished the last step, too.
                self._finish()
                return
            if self.cfg.real_time_factor > 0.0 and not self._due(now):
                return
            self._publish_state(self.ports.step(self.world.t))

    def _on_recorder_progress(self, msg: Header) -> None:
        steps = round(cv.time_from_msg(msg.stamp) / self.world.dt)
        self._recorded_steps = max(self._recorded_steps, steps)

    def _behind_recorder(self, now: float) -> bool:
        """Return whether to wait for the recorder, more than FLOW_STEPS steps behind.

        Writers keep only their last messages (KEEP_LAST): running further ahead of a
        recorder than that would lose messages from the bag. At the end, the recorder must
        have written the last step.
        """
        if not self.cfg.wait_for_subscribers or \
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
        target = (now - self._wall_start) * self.cfg.real_time_factor / self.world.dt
        return self.world.steps - self._steps_at_start < target

    def _unrecorded(self, now: float) -> list[str]:
        """Return the run's topics with a publisher that the recorder does not read yet.

        The recorder is the node publishing ``recorder/progress`` (none: nothing to wait
        for); the run's topics, those of the contract in the sim's namespace
        (:func:`mp_msgs_py.qos.run_profile`: not another run's below it). What the
        stages publish from the first step on (``tracker/step_done``, ``tracks/events``,
        plans) would otherwise miss the bag while the recorder has not subscribed to it
        yet: it subscribes to a topic once it has seen its publisher. (The reader as this
        node's graph shows it: the stage's writer matches it a moment later, which in
        lockstep the nodes' reports of their matched endpoints tell, else the
        STAGE_SETTLE covers.) A graph query per topic: looked at every
        RECORDER_LOOK s at most.
        """
        if now - self._recorder_looked < RECORDER_LOOK:
            return self._recorder_missing
        self._recorder_looked = now
        recorders = {(i.node_name, i.node_namespace) for i in
                     self.get_publishers_info_by_topic(self._progress_sub.topic_name)}
        missing = []
        if recorders:
            prefix = self.get_namespace().rstrip('/') + '/'
            for topic, _ in self.get_topic_names_and_types():
                if not topic.startswith(prefix) or \
                        qos.run_profile(topic[len(prefix):]) is None or \
                        topic == self._progress_sub.topic_name or \
                        self.count_publishers(topic) == 0:
                    continue
                readers = {(i.node_name, i.node_namespace) for i in
                           self.get_subscriptions_info_by_topic(topic)}
                if not readers & recorders:
                    missing.append(topic)
        self._recorder_missing = missing
        return missing

    def _cmd_readers(self) -> tuple[int, ...]:
        """Return how many subscriptions the graph has on each cmd_vel topic (the sim's too)."""
        return tuple(self.count_subscribers(s.topic_name) for s in self._cmd_subs)

    def _controllers(self) -> set[int]:
        return {i for i, sub in enumerate(self._cmd_subs) if sub.get_publisher_count() > 0}

    def _publish_state(self, box) -> None:
        self._io.publish(box)
        out = self.ports.last
        t = out.t
        log = self.get_logger()
        for target in out.exits:
            log.info(f'target_{target.target_id} left S at t={target.stamp:.2f} s')
        for cap, _ in out.captures:
            log.info(f'target_{cap.target_id} captured by pursuer_{cap.pursuer} at '
                     f't={cap.stamp:.2f} s')
        for col in out.collisions:
            log.warn(f'pursuer_{col.pursuer} collided with {col.other} at ({col.x:.2f}, '
                     f'{col.y:.2f}), t={col.stamp:.2f} s: stopped')
        for tid in out.entered:
            log.info(f'target_{tid} entered S at t={t:.2f} s')
        # Last of the step's state (the lockstep chain starts here); the markers, which no
        # stage reads, while the chain runs.
        self.master.notify(t, self._now(), Counter(topic for topic, _ in box))
        if self.cfg.lockstep:
            # The state at t = 0 (no step taken yet) is every stage's warm-up.
            self.master.begin(self._controllers(), self._now(), warm_up=self.world.steps == 0)
        rate = self.cfg.marker_rate
        if rate > 0.0 and t >= self._next_marker - 1e-9:
            self._next_marker = t + 1.0 / rate
            sc = self.world.scenario
            self._marker_pub.publish(robots_markers(
                t, out.pursuers, [p.sensor_radius for p in sc.pursuers],
                [p.platform_side for p in sc.pursuers], out.targets, lifetime=2.0 / rate))

    def _finish(self) -> None:
        w = self.world
        self.done = True
        self.get_logger().info(
            f'finished: t={w.t:.2f} s, {len(w.evaders)} targets, {len(w.captured)} captured, '
            f'{len(w.exited)} left S, {self.lockstep_timeouts} lockstep timeouts, '
            f'{self.flow_timeouts} waits for the recorder timed out, '
            f'{self._rejected} cmd_vel rejected')
        if self.cfg.status_file:
            self._write_status(Path(self.cfg.status_file))

    def _write_status(self, path: Path) -> None:
        """Write the run's status (atomically: a reader never sees half of it)."""
        status = {
            't': self.world.t, 'steps': self.world.steps,
            'lockstep_timeouts': self.lockstep_timeouts,
            # Each: the step whose answers were missing, and who had not answered; the sim
            # then stepped with their previous command.
            'timed_out_steps': [[t, late] for t, late in self.master.timed_out[:1000]],
            'recorder_wait_timeouts': self.flow_timeouts,
            'cmd_vel_refused': self._rejected}
        tmp = path.with_name(path.name + '.tmp')
        tmp.write_text(json.dumps(status) + '\n')
        os.replace(tmp, path)


def main(args: Optional[list[str]] = None) -> int:
    """Run the ``sim`` node until the scenario ends (or Ctrl-C)."""
    return run(SimNode, 'sim', args, done=lambda n: n.done and n.cfg.exit_at_end)


if __name__ == '__main__':
    sys.exit(main())
