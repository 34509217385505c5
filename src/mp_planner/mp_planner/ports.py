"""The planner stage's topics: the team's poses, captures, tracks in; plans, modes, targets out.

Per pursuer: ``plan`` (nav_msgs/Path, at every replan while it does not pursue), ``mode``
(std_msgs/String: detect, observe, pursue) and ``target`` (std_msgs/Int32, -1: none), both
latched and published when they change; and ``planner/status`` (diagnostic_msgs/
DiagnosticArray, every pursuer's mode and target stamped with the decision's sim time) at
every replan, so that a change is timed by sim time, not by its arrival.

What it takes is checked (:mod:`mp_msgs_py.validation`: finite values, well-formed ids,
semidefinite covariances); a message that fails is dropped and counted (``refused``).
"""

from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import Int32, Int32MultiArray, String

from mp_msgs_py import conversions as cv, names, qos, validation
from mp_msgs_py.ports import Outbox, Topic
from mp_msgs_py.scenario import Scenario
from mp_planner.coordinator import Decision
from mp_planner.stage import PlannerConfig, PlannerInputs, PlannerStage


class PlannerPorts:
    """Binds a :class:`PlannerStage` to its topics."""

    def __init__(self, scenario: Scenario, config: PlannerConfig = PlannerConfig(), *,
                 deferred: bool = False):
        """Bind a new stage of ``scenario``.

        ``deferred`` (the in-process runner): publish :class:`mp_msgs_py.conversions.Deferred`
        messages, read without being built, instead of rclpy messages.
        """
        self._encode = cv.Deferred if deferred else cv.build
        self.stage = PlannerStage(scenario, config)
        n = len(scenario.pursuers)
        self._n = n
        self._captures = {names.pursuer_topic(i, names.CAPTURES): i for i in range(n)}
        self.subscriptions = [
            Topic(names.PURSUER_POSES, PoseArray, qos.SENSOR_STREAM),
            *(Topic(t, Odometry, qos.EVENTS) for t in self._captures),
            Topic(names.TRACKS_PARTIAL, Odometry, qos.SENSOR_STREAM),
            Topic(names.TRACKS_CONFIRMED, Odometry, qos.SENSOR_STREAM),
            Topic(names.TRACK_EVENTS, Int32MultiArray, qos.SENSOR_STREAM)]
        self.publications = [
            *(Topic(names.pursuer_topic(i, leaf), kind, qos.LATCHED_STATE)
              for leaf, kind in ((names.PLAN, Path), (names.MODE, String),
                                 (names.TARGET, Int32)) for i in range(n)),
            Topic(names.PLANNER_STATUS, DiagnosticArray, qos.EVENTS)]
        self._inputs = PlannerInputs()
        c = self.stage.coordinator
        self._published = {i: (c.modes[i], c.targets[i]) for i in range(n)}
        self.last: Optional[Decision] = None
        self.refused = validation.Refusals()
        """Messages dropped: non-finite values, malformed ids, bad covariances, and
        states older than the latest taken (late or reordered: never a rollback)."""
        self._latest = validation.Latest()

    def take(self, topic: str, msg: Any) -> None:
        """Take a pose, a capture, a track estimate or the event counts, if usable."""
        try:
            if topic == names.PURSUER_POSES:
                stamp, poses = cv.read(msg, cv.checked_poses, self._n)
                self._latest.check(topic, 'poses', stamp)
                self._inputs.poses = dict(enumerate(poses))
            elif topic in self._captures:
                self._inputs.captures.append(validation.capture(
                    cv.capture_from_msg(msg, self._captures[topic])))
            elif topic == names.TRACK_EVENTS:
                self._inputs.events = validation.events(cv.events_from_msg(msg),
                                                        cv.events_data(msg))
            else:
                track = cv.read(msg, cv.checked_track)
                self._latest.check(track.track_id, f'track_{track.track_id}', track.stamp)
                self._inputs.tracks.append((track, topic == names.TRACKS_CONFIRMED))
        except ValueError as exc:  # a check, or a malformed id (child_frame_id)
            self.refused.add(topic, exc)

    def initial(self, t: float = 0.0) -> Outbox:
        """Return every pursuer's mode and target before the first decision."""
        c = self.stage.coordinator
        return [*((names.pursuer_topic(i, names.MODE), String(data=c.modes[i]))
                  for i in range(self._n)),
                *((names.pursuer_topic(i, names.TARGET), Int32(data=c.targets[i]))
                  for i in range(self._n)),
                # Copies: the coordinator's own dicts change at its decisions.
                (names.PLANNER_STATUS, self._encode(cv.status_to_msg, t, dict(c.modes),
                                                    dict(c.targets)))]

    def step(self, t: float) -> Outbox:
        """Replan if due at ``t``; return the plans, changed modes and targets, the status."""
        inputs, self._inputs = self._inputs, PlannerInputs()
        decision = self.stage.step(t, inputs)
        if decision is None:
            return []
        self.last = decision
        box: Outbox = []
        for i, mode in decision.modes.items():
            if i in decision.plans:
                box.append((names.pursuer_topic(i, names.PLAN),
                            self._encode(cv.path_to_msg, decision.t, decision.plans[i])))
            target = decision.targets[i]
            if mode != self._published[i][0]:
                box.append((names.pursuer_topic(i, names.MODE), String(data=mode)))
            if target != self._published[i][1]:
                box.append((names.pursuer_topic(i, names.TARGET), Int32(data=target)))
            self._published[i] = (mode, target)
        box.append((names.PLANNER_STATUS, self._encode(cv.status_to_msg, decision.t,
                                                       decision.modes, decision.targets)))
        return box
