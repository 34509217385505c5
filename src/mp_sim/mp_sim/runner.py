"""The deterministic in-process runner: the whole system's cores stepped in one process.

No DDS, no timers: each step goes through the same stages in the same order as the nodes in
lockstep (sim -> tracker -> planner -> pursuits -> sim), each core receiving what its node
would receive. Whatever crosses a topic between nodes is passed through that topic's codec
(a message object, not the wire), so that the cores see the same numbers as the nodes do
(a heading through a quaternion, a time through nanoseconds): the runner and the
multi-node system in lockstep then produce the same run, step for step.
"""

from dataclasses import dataclass

import numpy as np

from mp_msgs_py import conversions as cv, names
from mp_msgs_py.cadence import Cadence
from mp_msgs_py.scenario import Scenario
from mp_planner.coordinator import Coordinator
from mp_pursuit.pursuer import Pursuer, PursuitConfig
from mp_sim.run_data import RunData
from mp_sim.world import StepEvents, World
from mp_tracker.tracker import CONFIRMED, PARTIAL, TENTATIVE, Tracker, TrackerConfig


@dataclass(frozen=True)
class RunnerConfig:
    """The nodes' parameters that change a run (the launcher's defaults)."""

    tracker_rate: float = 10.0
    replan_rate: float = 1.0
    hypothesis_events: int = 2
    planner_track_timeout: float = 1.5
    pursuit: PursuitConfig = PursuitConfig()


def _wire_time(t: float) -> float:
    return cv.time_from_msg(cv.time_to_msg(t))


def run_in_process(scenario: Scenario, config: RunnerConfig = RunnerConfig()) -> RunData:
    """Run ``scenario`` to its end and return what a recorder would have seen."""
    world = World(scenario)
    n = len(scenario.pursuers)
    tracker = Tracker(TrackerConfig.for_scenario(scenario), scenario.boundary)
    tracker_cadence = Cadence(1.0 / config.tracker_rate)
    coordinator = Coordinator(scenario, config.replan_rate, config.hypothesis_events,
                              config.planner_track_timeout)
    pursuers = [Pursuer(p, scenario.boundary, scenario.obstacles, config.pursuit)
                for p in scenario.pursuers]
    rec = _Recorder(n)
    pending = []
    events = StepEvents(world.t)
    while True:
        t = _wire_time(world.t)
        # sim: the state and what happened in the step that ended now.
        odom = [cv.state_from_odometry(cv.odometry_from_state(s, world.t,
                                                              names.pursuer_base_frame(i)))
                for i, s in enumerate(world.pursuer_states())]
        dets = [cv.detection_from_msg(cv.detection_to_msg(d.detection), d.detection.sensor)
                for d in events.detections]
        rec.sim(t, odom, world.target_states(), dets, events)
        # tracker
        pending += dets
        if tracker_cadence.due(t):
            ready = [d for d in pending if d.stamp <= t + 1e-9]
            pending = [d for d in pending if d.stamp > t + 1e-9]
            tracker.process(ready)
            tracker.prune(t)
            published = []
            for status in (PARTIAL, CONFIRMED):
                for track in tracker.by_status(status):
                    est = cv.track_from_msg(cv.track_to_msg(track.estimate(t)))
                    published.append((est, status == CONFIRMED))
            counts = cv.events_from_msg(cv.events_to_msg({
                tr.track_id: tr.event_count() for tr in tracker.tracks.values()
                if tracker.status(tr) != TENTATIVE}))
            rec.tracks(published)
        else:
            published, counts = [], None
        # planner
        for i, (_, s) in enumerate(odom):
            coordinator.set_pose(i, s)
        for cap, _ in events.captures:
            coordinator.capture(cap.pursuer)
        for est, confirmed in published:
            coordinator.set_track(est, confirmed)
        if counts is not None:
            coordinator.set_events(counts)
        decision = coordinator.replan(t) if coordinator.due(t) else None
        # pursuits
        commands = []
        for i, p in enumerate(pursuers):
            for j, (_, s) in enumerate(odom):
                if j != i:
                    p.set_other(j, s.x, s.y, scenario.pursuers[j].platform_radius)
            for est, confirmed in published:
                if confirmed:
                    p.set_track(est)
            if decision is not None:
                if i in decision.plans:
                    p.set_plan(*cv.path_from_msg(cv.path_to_msg(t, decision.plans[i])))
                p.target = decision.targets[i]
                rec.mode(t, i, decision.modes[i])
            stamp, s = odom[i]
            cmd = p.command(t, stamp, s)
            commands.append(cv.twist_from_msg(cv.twist_to_msg(cmd.v, cmd.w)))
        if world.finished:
            break
        events = world.step([c[0] for c in commands], [c[1] for c in commands])
    rec.run.end_time = t
    return rec.finish()


class _Recorder:
    """Builds the :class:`RunData` a bag of the same run would give."""

    def __init__(self, n: int):
        self.run = RunData()
        self._pursuers: dict[int, list] = {i: [] for i in range(n)}
        self._targets: dict[int, list] = {}
        self._dets: list = []
        self._tracks: list = []
        self._modes = dict.fromkeys(range(n), 'detect')
        self.run.modes = [(0.0, i, 'detect') for i in range(n)]

    def sim(self, t: float, odom, targets, dets, events: StepEvents) -> None:
        for i, (stamp, s) in enumerate(odom):
            self._pursuers[i].append((stamp, s.x, s.y, s.theta, s.v, s.w))
        for s in targets:
            self._targets.setdefault(s.target_id, []).append((s.stamp, s.x, s.y, s.vx, s.vy))
        self._dets += [(d.stamp, d.sensor, d.x, d.y) for d in dets]
        self.run.captures += [cv.capture_from_msg(cv.capture_to_msg(c, tg), c.pursuer)
                              for c, tg in events.captures]
        self.run.exits += [cv.target_from_msg(cv.target_to_msg(tg)) for tg in events.exits]
        self.run.collisions += [(c.stamp, c.pursuer, c.x, c.y) for c in events.collisions]

    def tracks(self, published) -> None:
        for est, confirmed in published:
            self._tracks.append((est.stamp, est.track_id, est.x, est.y, est.vx, est.vy,
                                 float(confirmed)))
            if confirmed:
                self.run.confirmed.setdefault(est.track_id, (est.stamp, est.x, est.y))

    def mode(self, t: float, i: int, mode: str) -> None:
        if self._modes[i] != mode:
            self._modes[i] = mode
            self.run.modes.append((t, i, mode))

    def finish(self) -> RunData:
        run = self.run
        run.pursuers = {i: np.array(v) for i, v in self._pursuers.items()}
        run.targets = {i: np.array(v) for i, v in sorted(self._targets.items())}
        if self._dets:
            run.detections = np.array(sorted(self._dets))
        if self._tracks:
            run.tracks = np.array(sorted(self._tracks))
        return run
