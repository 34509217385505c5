"""The ``planner`` node: the upper-level controller of the paper, for every pursuer.

At ``replan_rate`` (sim time), and at once when a track is confirmed or gains an event or a
target is captured, it assigns pursuers to confirmed tracks (shortest predicted
interception, one per target, until capture or loss) and gives every other pursuer its
maximum-reward channel over the cells (observation of hypothesised tracks, one observer
per track, not one whose disc already covers the track: that would extend the current
event; coverage gain; distance). A partial track is hypothesised once it has
``hypothesis_events`` events. Its topics are :mod:`mp_planner.ports`'s (per pursuer
``plan``, ``mode``, ``target``; ``planner/status``), its parameters
:class:`~mp_planner.stage.PlannerConfig`'s; the decisions are
:class:`mp_planner.coordinator.Coordinator`'s, and this node only converts and draws them
(``markers/plans``).
"""

import sys
import time
from typing import Optional

from geometry_msgs.msg import Point
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.markers import cells_markers
from mp_msgs_py.nodes import keep_clock, run
from mp_msgs_py.parameters import declare_config
from mp_msgs_py.ports import connect
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_planner.coordinator import Decision
from mp_planner.ports import PlannerPorts
from mp_planner.stage import PlannerConfig


class PlannerNode(Node):
    """Decides every pursuer's mode, target and plan."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        keep_clock(self)
        d = ParameterDescriptor
        self.declare_parameter('scenario', DEFAULT_SCENARIO, d(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('lockstep', False, d(
            description='Decide on each step the tracker finished (tracker/step_done), then '
            'say so (planner/step_done), instead of on a timer', read_only=True))
        config = declare_config(self, PlannerConfig)
        sc = load_scenario(self.get_parameter('scenario').value)
        self.scenario = sc
        self.ports = PlannerPorts(sc, config)
        self.coordinator = self.ports.stage.coordinator
        self.gate = None
        if self.get_parameter('lockstep').value:
            # Markers after the notice: the pursuits do not wait for them.
            self.gate = StepGate(self, names.TRACKER_STEP_DONE, names.PLANNER_STEP_DONE,
                                 self._on_step, self._draw)
        self._drawing: Optional[Decision] = None
        # Running free, a tracker update is looked at on arrival: a replan due on an event
        # (the stage says) goes out now, not at the next tick.
        self._io = connect(self, self.ports, counted_by(self.gate),
                           on_taken=self._on_taken if self.gate is None else None)
        if self.gate is not None:
            self.gate.count_outputs(self._io.published)
        self._marker_pub = self.create_publisher(MarkerArray, names.PLAN_MARKERS,
                                                 qos.SENSOR_STREAM)
        if self.gate is None:
            # Often enough to answer events soon; the coordinator says when a replan is due.
            self.create_timer(min(0.1, 1.0 / config.replan_rate), self._on_timer)
        self._io.publish(self.ports.initial())

    @property
    def assigned(self) -> dict[int, int]:
        """Pursuer -> the track it pursues."""
        return self.coordinator.assigned

    @property
    def replans(self) -> int:
        """Replans done so far."""
        return self.coordinator.replans

    def _on_taken(self, topic: str) -> None:
        if topic == names.TRACK_EVENTS:
            self._on_timer()

    def _on_timer(self) -> None:
        self._on_step(self.get_clock().now().nanoseconds * 1e-9)

    def _on_step(self, t: float) -> None:
        start = time.perf_counter()
        box = self.ports.step(t)
        if not box:
            return
        self._io.publish(box)
        decision = self.ports.last
        for note in decision.notes:
            self.get_logger().info(note)
        self._drawing = decision
        if self.gate is None:
            self._draw(t)
        self.get_logger().info(f'replan {self.replans}: {1e3 * (time.perf_counter() - start):.1f}'
                               f' ms, {decision.hypotheses} hypotheses, {len(self.assigned)} '
                               'pursuing', throttle_duration_sec=10.0)

    def _draw(self, t: float) -> None:
        if self._drawing is not None:
            self._marker_pub.publish(self._markers(self._drawing))
            self._drawing = None

    def _markers(self, decision: Decision) -> MarkerArray:
        markers = MarkerArray()
        clear = Marker()
        clear.action = Marker.DELETEALL
        markers.markers.append(clear)
        for i, waypoints in decision.plans.items():
            if waypoints:
                s = self.coordinator.poses[i]
                markers.markers.append(_plan_marker(decision.t, i, (s.x, s.y), waypoints))
        if decision.cells is not None:
            d = decision.cells
            markers.markers += cells_markers(
                decision.t, [(list(c.polygon.exterior.coords), bool(c.label)) for c in d.cells],
                [(d.links.nodes[a]['centroid'], data['midpoint'], d.links.nodes[b]['centroid'])
                 for a, b, data in d.links.edges_data()])
        return markers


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
