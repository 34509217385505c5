"""The ``tracker`` node: every sensor's detections in, partial and confirmed tracks out.

The node is the tracker stage (:mod:`mp_tracker.stage`) bound to its topics
(:mod:`mp_tracker.ports`: the track layout is described there), its parameters declared from
:class:`~mp_tracker.stage.TrackerStageConfig`, and the lockstep gate: in lockstep it updates
on the steps the sim finished (``sim/step_done``) and then says so (``tracker/step_done``);
otherwise on a sim-time timer. The hypothesised rest of each line is drawn in
``markers/tracks`` (a band per hypothesis, a label ``track_<id>: l/k``).
"""

import sys
from typing import Optional

from geometry_msgs.msg import Point
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.hypothesis import hypothesis_band
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.nodes import run
from mp_msgs_py.parameters import declare_config
from mp_msgs_py.ports import connect
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_tracker.ports import TrackerPorts
from mp_tracker.stage import TrackerStageConfig
from mp_tracker.tracker import CONFIRMED, PARTIAL


class TrackerNode(Node):
    """Associates detections into tracks and publishes them by status."""

    def __init__(self, **kwargs):
        super().__init__('tracker', **kwargs)
        self.declare_parameter('scenario', DEFAULT_SCENARIO, ParameterDescriptor(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='Update on the steps the sim finished (sim/step_done), then say so '
            '(tracker/step_done), instead of on a timer', read_only=True))
        config = declare_config(self, TrackerStageConfig)
        sc = load_scenario(self.get_parameter('scenario').value)
        self.ports = TrackerPorts(sc, config)
        self.tracker = self.ports.stage.tracker
        self.gate = None
        if self.get_parameter('lockstep').value:
            # Markers after the notice: the planner does not wait for them.
            self.gate = StepGate(self, names.SIM_STEP_DONE, names.TRACKER_STEP_DONE,
                                 self._on_step, self._draw)
        self._drawing: Optional[float] = None
        self._io = connect(self, self.ports, counted_by(self.gate))
        self._marker_pub = self.create_publisher(MarkerArray, names.TRACK_MARKERS,
                                                 qos.SENSOR_STREAM)
        if self.gate is None:
            self.create_timer(1.0 / config.update_rate, self._on_timer)
        core = self.tracker.config
        self.get_logger().info(f'{len(sc.pursuers)} sensors, k = {core.k_confirm}, '
                               f'v_max {core.v_max:g} m/s, sigma {core.sigma:g} m')

    def _on_timer(self) -> None:
        self._on_step(self.get_clock().now().nanoseconds * 1e-9)

    def _on_step(self, t: float) -> None:
        box = self.ports.step(t)
        if not box:
            return
        self._io.publish(box)
        for note in self.ports.last.notes:
            self.get_logger().info(note)
        self._drawing = t
        if self.gate is None:
            self._draw(t)

    def _draw(self, t: float) -> None:
        if self._drawing is not None:
            self._marker_pub.publish(self._markers(self._drawing))
            self._drawing = None

    def _markers(self, now: float) -> MarkerArray:
        markers = MarkerArray()
        clear = Marker()
        clear.action = Marker.DELETEALL
        markers.markers.append(clear)
        for status in (PARTIAL, CONFIRMED):
            for track in self.tracker.by_status(status):
                markers.markers += self._track_markers(track, status, now)
        return markers

    def _track_markers(self, track, status: str, now: float) -> list[Marker]:
        est = track.estimate(now)
        # The planner's band of the same estimate (the one it plans with), as published.
        hyp = hypothesis_band(est, self.tracker.boundary)
        colour = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.9) if status == CONFIRMED else \
            ColorRGBA(r=1.0, g=0.6, b=0.0, a=0.9)
        out = []
        if hyp is not None:
            line = Marker()
            line.header.frame_id, line.header.stamp = names.MAP_FRAME, cv.time_to_msg(now)
            line.ns, line.id, line.type = 'hypotheses', track.track_id, Marker.LINE_STRIP
            line.pose.orientation.w = 1.0
            line.scale.x = 2.0 * hyp.half_width
            line.color = ColorRGBA(r=colour.r, g=colour.g, b=colour.b, a=0.35)
            line.points = [Point(x=float(x), y=float(y)) for x, y in hyp.points]
            out.append(line)
        label = Marker()
        label.header.frame_id, label.header.stamp = names.MAP_FRAME, cv.time_to_msg(now)
        label.ns, label.id, label.type = 'track_labels', track.track_id, Marker.TEXT_VIEW_FACING
        label.pose.position = Point(x=est.x, y=est.y + 0.3, z=0.3)
        label.pose.orientation.w = 1.0
        label.scale.z = 0.25
        label.color = colour
        label.text = f'track_{track.track_id}: {track.event_count()}/' \
            f'{self.tracker.config.k_confirm}'
        out.append(label)
        return out


def main(args: Optional[list[str]] = None) -> int:
    """Run the tracker until Ctrl-C."""
    return run(TrackerNode, 'tracker', args)


if __name__ == '__main__':
    sys.exit(main())
