"""The ``planner`` node: the upper-level controller of the paper, for every pursuer.

At ``replan_rate`` (sim time), and at once when a track is confirmed or gains an event or a
target is captured, it assigns pursuers to confirmed tracks (shortest predicted
interception, one per target, until capture or loss) and gives every other pursuer its
maximum-reward channel over the cells (observation of hypothesised tracks, one observer
per track, not one whose disc already covers the track: that would extend the current
event; coverage gain; distance). A partial track is hypothesised once it has
``hypothesis_events`` events. Per pursuer it publishes ``plan`` (nav_msgs/Path), ``mode``
(std_msgs/String: detect, observe, pursue) and ``target`` (std_msgs/Int32, -1: none).
The decisions are :class:`mp_planner.coordinator.Coordinator`'s; this node only converts.
"""

from functools import partial
import sys
import time
from typing import Optional

from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, Int32, Int32MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.markers import cells_markers
from mp_msgs_py.nodes import float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_planner.coordinator import Coordinator, Decision


class PlannerNode(Node):
    """Decides every pursuer's mode, target and plan."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        d = ParameterDescriptor
        self.declare_parameter('scenario', DEFAULT_SCENARIO, d(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('replan_rate', 1.0, d(
            description='Replans per simulated second (and one at once on an event: a track '
            'confirmed or gaining an event, a capture)',
            floating_point_range=float_range(0.01, 100.0), read_only=True))
        self.declare_parameter('hypothesis_events', 2, d(
            description='Events after which a partial track is hypothesised (observed)',
            integer_range=int_range(1, 100), read_only=True))
        self.declare_parameter('track_timeout', 1.5, d(
            description='A track not updated for this long (s) is forgotten',
            floating_point_range=float_range(0.1, 600.0), read_only=True))
        self.declare_parameter('lockstep', False, d(
            description='Decide on each step the tracker finished (tracker/step_done), then '
            'say so (planner/step_done), instead of on a timer', read_only=True))
        p = self.get_parameter
        sc = load_scenario(p('scenario').value)
        self.scenario = sc
        self.coordinator = Coordinator(sc, p('replan_rate').value, p('hypothesis_events').value,
                                       p('track_timeout').value)
        n = len(sc.pursuers)
        self._plan_pubs = [self.create_publisher(Path, names.pursuer_topic(i, names.PLAN),
                                                 qos.LATCHED_STATE) for i in range(n)]
        self._mode_pubs = [self.create_publisher(String, names.pursuer_topic(i, names.MODE),
                                                 qos.LATCHED_STATE) for i in range(n)]
        self._target_pubs = [self.create_publisher(
            Int32, names.pursuer_topic(i, names.TARGET), qos.LATCHED_STATE) for i in range(n)]
        self._marker_pub = self.create_publisher(MarkerArray, names.PLAN_MARKERS,
                                                 qos.SENSOR_STREAM)
        self.gate = None
        if p('lockstep').value:
            self.gate = StepGate(self, names.TRACKER_STEP_DONE, names.PLANNER_STEP_DONE,
                                 self._on_step)
        counted = counted_by(self.gate)
        for i in range(n):
            self.create_subscription(Odometry, names.pursuer_topic(i, names.ODOM),
                                     counted(partial(self._on_odom, i)), qos.SENSOR_STREAM)
            self.create_subscription(Odometry, names.pursuer_topic(i, names.CAPTURES),
                                     counted(partial(self._on_capture, i)), qos.EVENTS)
        self.create_subscription(Odometry, names.TRACKS_PARTIAL,
                                 counted(partial(self._on_track, False)), qos.SENSOR_STREAM)
        self.create_subscription(Odometry, names.TRACKS_CONFIRMED,
                                 counted(partial(self._on_track, True)), qos.SENSOR_STREAM)
        self.create_subscription(Int32MultiArray, names.TRACK_EVENTS, counted(self._on_events),
                                 qos.SENSOR_STREAM)
        if self.gate is None:
            # Often enough to answer events soon; the coordinator says when a replan is due.
            self.create_timer(min(0.1, 1.0 / p('replan_rate').value), self._on_timer)
        self._published = {}
        for i in range(n):
            self._published[i] = (self.coordinator.modes[i], self.coordinator.targets[i])
            self._mode_pubs[i].publish(String(data=self.coordinator.modes[i]))
            self._target_pubs[i].publish(Int32(data=self.coordinator.targets[i]))

    @property
    def assigned(self) -> dict[int, int]:
        """Pursuer -> the track it pursues."""
        return self.coordinator.assigned

    @property
    def replans(self) -> int:
        """Replans done so far."""
        return self.coordinator.replans

    def _on_odom(self, index: int, msg: Odometry) -> None:
        self.coordinator.set_pose(index, cv.state_from_odometry(msg)[1])

    def _on_capture(self, index: int, msg: Odometry) -> None:
        cap = cv.capture_from_msg(msg, index)
        track = self.coordinator.capture(index)
        if track is not None:
            self.get_logger().info(f'pursuer_{index} captured its target (track_{track}, '
                                   f'target_{cap.target_id}): back to detection')

    def _on_track(self, confirmed: bool, msg: Odometry) -> None:
        self.coordinator.set_track(cv.track_from_msg(msg), confirmed)

    def _on_events(self, msg: Int32MultiArray) -> None:
        self.coordinator.set_events(cv.events_from_msg(msg))

    def _on_timer(self) -> None:
        self._on_step(self.get_clock().now().nanoseconds * 1e-9)

    def _on_step(self, t: float) -> None:
        if not self.coordinator.due(t):
            return
        start = time.perf_counter()
        decision = self.coordinator.replan(t)
        self._publish(decision)
        self.get_logger().info(f'replan {self.replans}: {1e3 * (time.perf_counter() - start):.1f}'
                               f' ms, {decision.hypotheses} hypotheses, {len(self.assigned)} '
                               'pursuing', throttle_duration_sec=10.0)

    def _publish(self, decision: Decision) -> None:
        for note in decision.notes:
            self.get_logger().info(note)
        markers = MarkerArray()
        clear = Marker()
        clear.action = Marker.DELETEALL
        markers.markers.append(clear)
        for i, mode in decision.modes.items():
            if i in decision.plans:
                waypoints = decision.plans[i]
                self._plan_pubs[i].publish(cv.path_to_msg(decision.t, waypoints))
                if waypoints:
                    s = self.coordinator.poses[i]
                    markers.markers.append(_plan_marker(decision.t, i, (s.x, s.y), waypoints))
            if mode != self._published[i][0]:
                self._mode_pubs[i].publish(String(data=mode))
            if decision.targets[i] != self._published[i][1]:
                self._target_pubs[i].publish(Int32(data=decision.targets[i]))
            self._published[i] = (mode, decision.targets[i])
        if decision.cells is not None:
            d = decision.cells
            markers.markers += cells_markers(
                decision.t, [(list(c.polygon.exterior.coords), bool(c.label)) for c in d.cells],
                [(d.graph.nodes[a]['centroid'], data['midpoint'], d.graph.nodes[b]['centroid'])
                 for a, b, data in d.graph.edges(data=True)])
        self._marker_pub.publish(markers)


def _plan_marker(stamp: float, index: int, start, waypoints) -> Marker:
    m = Marker()
    m.header.frame_id, m.header.stamp = names.MAP_FRAME, cv.time_to_msg(stamp)
    m.ns, m.id, m.type = 'plans', index, Marker.LINE_STRIP
    m.pose.orientation.w = 1.0
    m.scale.x = 0.04
    m.color = ColorRGBA(r=0.1, g=0.6, b=0.1, a=0.9)
    m.points = [Point(x=float(x), y=float(y)) for x, y in [start, *waypoints]]
    return m


def main(args: Optional[list[str]] = None) -> int:
    """Run the planner until Ctrl-C."""
    return run(PlannerNode, 'planner', args)


if __name__ == '__main__':
    sys.exit(main())
