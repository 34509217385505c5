"""The sim stage's topics: ``cmd_vel`` in; clock, odometry, sensing, events, truth out."""

from typing import Any

from geometry_msgs.msg import PointStamped, PoseArray, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from mp_msgs_py import conversions as cv, names, qos, validation
from mp_msgs_py.ports import Outbox, Topic
from mp_msgs_py.scenario import Scenario
from mp_sim.stage import SimConfig, SimInputs, SimOutputs, SimStage


class SimPorts:
    """Binds a :class:`SimStage` to its topics."""

    def __init__(self, scenario: Scenario, config: SimConfig = SimConfig(), *,
                 deferred: bool = False):
        """Bind a new stage of ``scenario``.

        ``deferred`` (the in-process runner): publish :class:`mp_msgs_py.conversions.Deferred`
        messages, read without being built, instead of rclpy messages.
        """
        self._encode = cv.Deferred if deferred else cv.build
        self.stage = SimStage(scenario, config)
        n = len(scenario.pursuers)
        self._cmd_topics = {names.pursuer_topic(i, names.CMD_VEL): i for i in range(n)}
        self.subscriptions = [Topic(t, Twist, qos.COMMAND) for t in self._cmd_topics]
        per = [(names.ODOM, Odometry, qos.SENSOR_STREAM),
               (names.DETECTIONS, PoseWithCovarianceStamped, qos.SENSOR_STREAM),
               (names.CAPTURES, Odometry, qos.EVENTS),
               (names.COLLISIONS, PointStamped, qos.EVENTS)]
        self.publications = [
            Topic(names.CLOCK, Clock, qos.CLOCK),
            *(Topic(names.pursuer_topic(i, leaf), kind, profile)
              for leaf, kind, profile in per for i in range(n)),
            Topic(names.PURSUER_POSES, PoseArray, qos.SENSOR_STREAM),
            Topic(names.GROUND_TRUTH_TARGETS, Odometry, qos.SENSOR_STREAM),
            Topic(names.TARGET_EXITS, Odometry, qos.EVENTS)]
        # Named once: a step publishes every pursuer's odometry.
        self._odom_topics = [names.pursuer_topic(i, names.ODOM) for i in range(n)]
        self._frames = [names.pursuer_base_frame(i) for i in range(n)]
        self._inputs = SimInputs()
        self.refused = validation.Refusals()
        """cmd_vel messages refused (non-finite values)."""
        self.last: SimOutputs | None = None

    @property
    def rejected(self) -> int:
        """How many cmd_vel messages were refused."""
        return self.refused.count

    def take(self, topic: str, msg: Any) -> None:
        """Take a pursuer's ``cmd_vel``; a non-finite one is refused and counted."""
        i = self._cmd_topics[topic]
        v, w = cv.twist_from_msg(msg)
        try:
            validation.finite('cmd_vel', v, w)
        except validation.MessageError as exc:
            self.refused.add(topic, exc)
            return
        self._inputs.commands[i] = (v, w)

    def start(self) -> Outbox:
        """Return the messages of the state at t = 0."""
        return self._publish(self.stage.start())

    def step(self, t: float) -> Outbox:
        """Advance the world one step with the commands taken; return the new state."""
        inputs, self._inputs = self._inputs, SimInputs()
        return self._publish(self.stage.step(t, inputs))

    def _publish(self, out: SimOutputs) -> Outbox:
        self.last = out
        t, enc = out.t, self._encode
        box: Outbox = [(names.CLOCK, enc(cv.clock_msg, t))]
        # The detections first after the clock: they start the chain to the commands
        # (tracker, planner, pursuits), which running free reacts to them at once.
        box += [(names.pursuer_topic(d.sensor, names.DETECTIONS), enc(cv.detection_to_msg, d))
                for d in out.detections]
        odometry = cv.odometry_from_state
        box += [(topic, enc(odometry, s, t, frame))
                for topic, s, frame in zip(self._odom_topics, out.pursuers, self._frames)]
        box.append((names.PURSUER_POSES, enc(cv.poses_to_msg, t, out.pursuers)))
        box += [(names.GROUND_TRUTH_TARGETS, enc(cv.target_to_msg, s)) for s in out.targets]
        box += [(names.TARGET_EXITS, enc(cv.target_to_msg, s)) for s in out.exits]
        box += [(names.pursuer_topic(c.pursuer, names.CAPTURES), enc(cv.capture_to_msg, c, s))
                for c, s in out.captures]
        box += [(names.pursuer_topic(c.pursuer, names.COLLISIONS),
                 enc(cv.collision_to_msg, c)) for c in out.collisions]
        return box
