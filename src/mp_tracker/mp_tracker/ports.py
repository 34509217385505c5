"""The tracker stage's topics: detections in; partial and confirmed tracks, events out.

Track layout (no single standard message holds a track): one nav_msgs/Odometry per track
and update, ``child_frame_id`` ``track_<id>`` (see :mod:`mp_msgs_py.conversions`), partial
tracks (0 < l < k events) on ``tracks/partial``, confirmed ones (l >= k) on
``tracks/confirmed``; the event counts l on ``tracks/events`` (rows: track id, l).
"""

from typing import Any, Optional

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Int32MultiArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.ports import Outbox, Topic
from mp_msgs_py.scenario import Scenario
from mp_tracker.stage import TrackerInputs, TrackerOutputs, TrackerStage, TrackerStageConfig


class TrackerPorts:
    """Binds a :class:`TrackerStage` to its topics."""

    def __init__(self, scenario: Scenario, config: TrackerStageConfig = TrackerStageConfig()):
        self.stage = TrackerStage(scenario, config)
        self._sensor_of = {names.pursuer_topic(i, names.DETECTIONS): i
                           for i in range(len(scenario.pursuers))}
        self.subscriptions = [Topic(t, PoseWithCovarianceStamped, qos.SENSOR_STREAM)
                              for t in self._sensor_of]
        self.publications = [Topic(names.TRACKS_PARTIAL, Odometry, qos.SENSOR_STREAM),
                             Topic(names.TRACKS_CONFIRMED, Odometry, qos.SENSOR_STREAM),
                             Topic(names.TRACK_EVENTS, Int32MultiArray, qos.SENSOR_STREAM)]
        self._inputs = TrackerInputs()
        self.last: Optional[TrackerOutputs] = None

    def take(self, topic: str, msg: Any) -> None:
        """Take one detection (its sensor is the topic's pursuer)."""
        self._inputs.detections.append(cv.detection_from_msg(msg, self._sensor_of[topic]))

    def step(self, t: float) -> Outbox:
        """Update the tracks if due at ``t``; return the tracks and counts to publish."""
        inputs, self._inputs = self._inputs, TrackerInputs()
        out = self.stage.step(t, inputs)
        if out is None:
            return []
        self.last = out
        return [*((names.TRACKS_PARTIAL, cv.track_to_msg(e)) for e in out.partial),
                *((names.TRACKS_CONFIRMED, cv.track_to_msg(e)) for e in out.confirmed),
                (names.TRACK_EVENTS, cv.events_to_msg(out.events))]
