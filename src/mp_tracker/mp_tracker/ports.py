"""The tracker stage's topics: detections, captures in; partial and confirmed tracks, events out.

Track layout (no single standard message holds a track): one nav_msgs/Odometry per track
and update, ``child_frame_id`` ``track_<id>`` (see :mod:`mp_msgs_py.conversions`), partial
tracks (0 < l < k events) on ``tracks/partial``, confirmed ones (l >= k) on
``tracks/confirmed``; the event counts l on ``tracks/events`` (rows: track id, l).

A detection is taken only if it can be used (:func:`mp_msgs_py.validation.detection`:
finite, its covariance positive definite or absent), lies where some sensor could see it
(the workspace's bounding box grown by the largest sensor radius and 5 sigma), is stamped
within :data:`WINDOW` of the last step, and is one of the first ``max_detections`` of its
sensor at its sampling instant; the others are dropped and counted (``refused``). A capture
(``pursuer_<i>/captures``, as the planner takes it) ends its target's track; one taken
before (a repeat) is refused.
"""

from collections import Counter
import math
from typing import Any, Optional

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Int32MultiArray

from mp_msgs_py import conversions as cv, names, qos, validation
from mp_msgs_py.ports import Outbox, Topic
from mp_msgs_py.scenario import Scenario
from mp_tracker.stage import TrackerInputs, TrackerOutputs, TrackerStage, TrackerStageConfig

WINDOW = 10.0
"""Seconds (sim time) from the last step beyond which a detection's stamp is refused."""


class TrackerPorts:
    """Binds a :class:`TrackerStage` to its topics."""

    def __init__(self, scenario: Scenario, config: TrackerStageConfig = TrackerStageConfig(),
                 *, deferred: bool = False):
        """Bind a new stage of ``scenario``.

        ``deferred`` (the in-process runner): publish :class:`mp_msgs_py.conversions.Deferred`
        messages, read without being built, instead of rclpy messages.
        """
        self._encode = cv.Deferred if deferred else cv.build
        self.stage = TrackerStage(scenario, config)
        self._sensor_of = {names.pursuer_topic(i, names.DETECTIONS): i
                           for i in range(len(scenario.pursuers))}
        self._topic_of = {i: topic for topic, i in self._sensor_of.items()}
        self._captures = {names.pursuer_topic(i, names.CAPTURES): i
                          for i in range(len(scenario.pursuers))}
        self.subscriptions = [*(Topic(t, PoseWithCovarianceStamped, qos.SENSOR_STREAM)
                                for t in self._sensor_of),
                              *(Topic(t, Odometry, qos.EVENTS) for t in self._captures)]
        self._caught: set[tuple[int, int]] = set()
        self.publications = [Topic(names.TRACKS_PARTIAL, Odometry, qos.SENSOR_STREAM),
                             Topic(names.TRACKS_CONFIRMED, Odometry, qos.SENSOR_STREAM),
                             Topic(names.TRACK_EVENTS, Int32MultiArray, qos.SENSOR_STREAM)]
        self._inputs = TrackerInputs()
        self.last: Optional[TrackerOutputs] = None
        self.refused = validation.Refusals()
        """Detections dropped: unusable, out of place or time, or over the rate limit."""
        xs, ys = zip(*scenario.boundary)
        margin = max(p.sensor_radius for p in scenario.pursuers) + \
            5.0 * scenario.sensing.noise_sigma + 1.0
        self._box = (min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin)
        self._rate = scenario.sensing.rate
        self._max = config.max_detections
        self._per_instant: dict[tuple[int, int], int] = {}
        # The earliest instant counted in _per_instant (inf: none): a step asks whether any is
        # older than the window, and a 20-pursuer run holds hundreds.
        self._first_instant: float = math.inf
        self._now = 0.0

    def take(self, topic: str, msg: Any) -> None:
        """Take one detection (its sensor is the topic's pursuer) or capture, if usable."""
        if topic in self._captures:
            try:
                cap = validation.capture(cv.capture_from_msg(msg, self._captures[topic]))
                if (cap.pursuer, cap.target_id) in self._caught:
                    raise validation.MessageError(
                        f'target_{cap.target_id} was caught by pursuer_{cap.pursuer} '
                        'before: a repeat')
            except ValueError as exc:
                self.refused.add(topic, exc)
                return
            self._caught.add((cap.pursuer, cap.target_id))
            self._inputs.captures.append(cap)
            return
        sensor = self._sensor_of[topic]
        try:
            det = validation.detection(cv.detection_from_msg(msg, sensor))
            x0, y0, x1, y1 = self._box
            if not (x0 <= det.x <= x1 and y0 <= det.y <= y1):
                raise validation.MessageError(
                    f'detection at ({det.x:g}, {det.y:g}): no sensor can see there')
            if abs(det.stamp - self._now) > WINDOW:
                raise validation.MessageError(
                    f'detection stamped {det.stamp:.3f} s, more than {WINDOW:g} s from now '
                    f'({self._now:.3f} s)')
            key = (sensor, round(det.stamp * self._rate))
            seen = self._per_instant.get(key, 0)
            if seen >= self._max:
                raise validation.MessageError(
                    f'more than {self._max} detections at one sampling instant '
                    f'({det.stamp:.3f} s): rate limit (max_detections)')
        except ValueError as exc:
            self.refused.add(topic, exc)
            return
        self._per_instant[key] = seen + 1
        if key[1] < self._first_instant:
            self._first_instant = key[1]
        self._inputs.detections.append(det)

    @property
    def newest_pending(self) -> Optional[float]:
        """The latest stamp of the detections taken since the last step (None: none)."""
        dets = self._inputs.detections
        return max(d.stamp for d in dets) if dets else None

    def pending_steps(self) -> dict[float, Counter]:
        """Return the detections taken since the last step: stamp -> count by topic."""
        out: dict[float, Counter] = {}
        for d in self._inputs.detections:
            out.setdefault(d.stamp, Counter())[self._topic_of[d.sensor]] += 1
        return out

    def step(self, t: float) -> Outbox:
        """Update the tracks if due at ``t``; return the tracks and counts to publish."""
        self._now = t
        oldest = math.floor((t - WINDOW) * self._rate)
        if self._first_instant < oldest:
            self._per_instant = {key: n for key, n in self._per_instant.items()
                                 if key[1] >= oldest}
            self._first_instant = min((k for _, k in self._per_instant), default=math.inf)
        inputs, self._inputs = self._inputs, TrackerInputs()
        out = self.stage.step(t, inputs)
        if out is None:
            return []
        self.last = out
        enc = self._encode
        return [*((names.TRACKS_PARTIAL, enc(cv.track_to_msg, e)) for e in out.partial),
                *((names.TRACKS_CONFIRMED, enc(cv.track_to_msg, e)) for e in out.confirmed),
                (names.TRACK_EVENTS, enc(cv.events_to_msg, out.events))]
