"""The pursuit stage's topics (one pursuer): odometry, poses, plan, target, tracks in; cmd_vel out.

Names are relative to the run's namespace (``pursuer_<i>/odom``, ``tracks/confirmed``); the
node, which lives in ``pursuer_<i>``, resolves them (:func:`resolve`). Besides ``cmd_vel``
the stage publishes, while it pursues, its planned interception point and path.

What it takes is checked (:mod:`mp_msgs_py.validation`: finite values, well-formed ids,
semidefinite covariances, a target that is a track id or -1); a message that fails is
dropped and counted (``refused``).
"""

from typing import Any, Optional

from geometry_msgs.msg import PointStamped, PoseArray, Twist
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import Int32

from mp_msgs_py import conversions as cv, names, qos, validation
from mp_msgs_py.ports import Outbox, Topic
from mp_msgs_py.scenario import Scenario
from mp_pursuit.pursuer import Command, PursuitConfig
from mp_pursuit.stage import PursuitInputs, PursuitStage


class PursuitPorts:
    """Binds the :class:`PursuitStage` of pursuer ``index`` to its topics."""

    def __init__(self, scenario: Scenario, index: int, config: PursuitConfig = PursuitConfig(),
                 *, deferred: bool = False):
        """Bind a new stage of pursuer ``index`` of ``scenario``.

        ``deferred`` (the in-process runner): publish :class:`mp_msgs_py.conversions.Deferred`
        messages, read without being built, instead of rclpy messages.
        """
        self._encode = cv.Deferred if deferred else cv.build
        self.stage = PursuitStage(scenario, index, config)
        own = names.pursuer_topic
        self.odom_topic = own(index, names.ODOM)
        self.cmd_topic = own(index, names.CMD_VEL)
        self._plan, self._target = own(index, names.PLAN), own(index, names.TARGET)
        self._point, self._path = own(index, names.INTERCEPT_POINT), own(index,
                                                                         names.INTERCEPT_PATH)
        self._index, self._n = index, len(scenario.pursuers)
        self.subscriptions = [
            Topic(self.odom_topic, Odometry, qos.SENSOR_STREAM),
            Topic(self._plan, Path, qos.LATCHED_STATE),
            Topic(self._target, Int32, qos.LATCHED_STATE),
            Topic(names.TRACKS_CONFIRMED, Odometry, qos.SENSOR_STREAM),
            # A strategy may pursue a partial track (one whose line is already tight).
            Topic(names.TRACKS_PARTIAL, Odometry, qos.SENSOR_STREAM),
            # The other robots' poses (one message a step, not their n - 1 odometries).
            Topic(names.PURSUER_POSES, PoseArray, qos.SENSOR_STREAM)]
        self.publications = [Topic(self.cmd_topic, Twist, qos.COMMAND),
                             Topic(self._point, PointStamped, qos.LATCHED_STATE),
                             Topic(self._path, Path, qos.LATCHED_STATE)]
        self._inputs = PursuitInputs()
        self.last: Optional[Command] = None
        self.refused = validation.Refusals()
        """Messages dropped: non-finite values, malformed ids, bad covariances, and
        states older than the latest taken (late or reordered: never a rollback)."""
        self._latest = validation.Latest()

    def take(self, topic: str, msg: Any) -> None:
        """Take the odometry, the team's poses, a plan, a target or a track, if usable."""
        try:
            if topic == names.PURSUER_POSES:
                stamp, poses = cv.read(msg, cv.checked_poses, self._n)
                self._latest.check(topic, 'poses', stamp)
                others = self._inputs.others
                for j, pose in enumerate(poses):
                    if j != self._index:
                        others[j] = pose
            elif topic == self.odom_topic:
                odom = cv.read(msg, cv.checked_odometry)
                self._latest.check(topic, 'odometry', odom[0])
                self._inputs.odom = odom
            elif topic == self._plan:
                plan = validation.path(*cv.path_from_msg(msg))
                self._latest.check(topic, 'plan', plan[0], strict=True)
                self._inputs.plan = plan
            elif topic == self._target:
                self._inputs.target = validation.target_id(msg.data)
            else:
                track = cv.read(msg, cv.checked_track)
                self._latest.check(track.track_id, f'track_{track.track_id}', track.stamp)
                self._inputs.tracks.append(track)
        except ValueError as exc:  # a check, or a malformed id (child_frame_id)
            self.refused.add(topic, exc)

    @property
    def odom_stamp(self) -> Optional[float]:
        """The stamp of the latest odometry taken (applied or not), if any."""
        odom = self._inputs.odom or self.stage.odom
        return None if odom is None else odom[0]

    def step(self, t: float) -> Outbox:
        """Return the command at ``t`` (and the interception planned), nothing before odom."""
        inputs, self._inputs = self._inputs, PursuitInputs()
        cmd = self.stage.step(t, inputs)
        self.last = cmd
        if cmd is None:
            return []
        box: Outbox = []
        if not cmd.stopped and cmd.intercept is not None:
            x, y, path = cmd.intercept
            box += [(self._point, self._encode(_point, t, x, y)),
                    (self._path, self._encode(cv.path_to_msg, t, path))]
        v, w = (0.0, 0.0) if cmd.stopped else (cmd.v, cmd.w)
        box.append((self.cmd_topic, self._encode(cv.twist_to_msg, v, w)))
        return box


def resolve(node_namespace: str, topic: str) -> str:
    """Return ``topic`` (relative to the run) as a node in ``node_namespace`` names it.

    The node's own topics stay relative (so ``-r cmd_vel:=...`` remaps them); the others are
    taken from the run's namespace, the parent of the node's.
    """
    own = node_namespace.rstrip('/').rsplit('/', 1)[-1] + '/'
    if topic.startswith(own):
        return topic[len(own):]
    return names.system_topic(node_namespace, topic)


def _point(stamp: float, x: float, y: float) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = cv.time_to_msg(stamp)
    msg.header.frame_id = names.MAP_FRAME
    msg.point.x, msg.point.y = float(x), float(y)
    return msg
