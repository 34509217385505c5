"""The deterministic in-process runner: the whole system's cores stepped in one process.

No DDS, no timers: each step goes through the same stages in the same order as the nodes in
lockstep (sim -> tracker -> planner -> pursuits -> sim), each core receiving what its node
would receive. Whatever crosses a topic between nodes is passed through that topic's codec
(a message object, not the wire), so that the cores see the same numbers as the nodes do
(a heading through a quaternion, a time through nanoseconds): the runner and the
multi-node system in lockstep then produce the same run, step for step.
"""

from dataclasses import dataclass

from std_msgs.msg import String

from mp_bringup.run_data import run_from_messages, RunData
from mp_msgs_py import conversions as cv, names
from mp_msgs_py.cadence import Cadence
from mp_msgs_py.scenario import Scenario
from mp_planner.coordinator import Coordinator
from mp_pursuit.pursuer import Pursuer, PursuitConfig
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
    wire: list[tuple[str, int, object]] = []  # what a recorder would have written

    def send(topic: str, t: float, msg):
        wire.append((topic if topic.startswith('/') else f'/{topic}', round(t * 1e9), msg))
        return msg
    modes = dict.fromkeys(range(n), 'detect')
    for i, mode in modes.items():
        send(names.pursuer_topic(i, names.MODE), 0.0, String(data=mode))
    pending = []
    events = StepEvents(world.t)
    while True:
        t = _wire_time(world.t)
        # sim: the state and what happened in the step that ended now.
        send(names.CLOCK, t, cv.clock_msg(world.t))
        odom = [cv.state_from_odometry(send(names.pursuer_topic(i, names.ODOM), t,
                                            cv.odometry_from_state(
                                                s, world.t, names.pursuer_base_frame(i))))
                for i, s in enumerate(world.pursuer_states())]
        for target in world.target_states():
            send(names.GROUND_TRUTH_TARGETS, t, cv.target_to_msg(target))
        dets = [cv.detection_from_msg(send(names.pursuer_topic(d.detection.sensor,
                                                               names.DETECTIONS), t,
                                           cv.detection_to_msg(d.detection)),
                                      d.detection.sensor) for d in events.detections]
        for target in events.exits:
            send(names.TARGET_EXITS, t, cv.target_to_msg(target))
        for cap, target in events.captures:
            send(names.pursuer_topic(cap.pursuer, names.CAPTURES), t,
                 cv.capture_to_msg(cap, target))
        for col in events.collisions:
            send(names.pursuer_topic(col.pursuer, names.COLLISIONS), t,
                 cv.collision_to_msg(col))
        # tracker
        pending += dets
        published, counts = [], None
        if tracker_cadence.due(t):
            ready = [d for d in pending if d.stamp <= t + 1e-9]
            pending = [d for d in pending if d.stamp > t + 1e-9]
            tracker.process(ready)
            tracker.prune(t)
            for status, topic in ((PARTIAL, names.TRACKS_PARTIAL),
                                  (CONFIRMED, names.TRACKS_CONFIRMED)):
                for track in tracker.by_status(status):
                    msg = send(topic, t, cv.track_to_msg(track.estimate(t)))
                    published.append((cv.track_from_msg(msg), status == CONFIRMED))
            counts = cv.events_from_msg(cv.events_to_msg({
                tr.track_id: tr.event_count() for tr in tracker.tracks.values()
                if tracker.status(tr) != TENTATIVE}))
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
        if decision is not None:
            for i, mode in decision.modes.items():
                if modes[i] != mode:
                    modes[i] = mode
                    send(names.pursuer_topic(i, names.MODE), t, String(data=mode))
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
            stamp, s = odom[i]
            cmd = p.command(t, stamp, s)
            commands.append(cv.twist_from_msg(cv.twist_to_msg(cmd.v, cmd.w)))
        if world.finished:
            break
        events = world.step([c[0] for c in commands], [c[1] for c in commands])
    return run_from_messages(wire)
