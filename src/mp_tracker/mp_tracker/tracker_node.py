"""The ``tracker`` node: every sensor's detections in, partial and confirmed tracks out.

Track layout (no single standard message holds a track): one nav_msgs/Odometry per track
and update, ``child_frame_id`` ``track_<id>``, position at the stamp with its covariance,
heading as the orientation, speed as ``twist.linear.x`` with the velocity covariance (body
frame); partial tracks (0 < l < k events) on ``tracks/partial``, confirmed ones (l >= k) on
``tracks/confirmed``. The event counts l are on ``tracks/events`` (rows: track id, l); the
hypothesised rest of each line is in the markers (``markers/tracks``: a band per hypothesis,
a label ``track_<id>: l/k``).
"""

from functools import partial
import sys
from typing import Optional

from geometry_msgs.msg import Point, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    ParameterDescriptor,
)
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, Int32MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.cadence import Cadence
from mp_msgs_py.lockstep import counted_by, StepGate
from mp_msgs_py.nodes import float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_tracker.tracker import CONFIRMED, PARTIAL, TENTATIVE, Tracker, TrackerConfig

FROM_SCENARIO = 0.0


class TrackerNode(Node):
    """Associates detections into tracks and publishes them by status."""

    def __init__(self, **kwargs):
        super().__init__('tracker', **kwargs)
        d = ParameterDescriptor
        self.declare_parameter('scenario', DEFAULT_SCENARIO, d(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('k_confirm', 0, d(
            description='Detection events to confirm a track; 0 takes the scenario value',
            integer_range=int_range(0, 100), read_only=True))
        self.declare_parameter('v_max', FROM_SCENARIO, d(
            description='Speed limit of targets for the kinematic gate (m/s); 0: scenario',
            floating_point_range=float_range(0.0, 100.0), read_only=True))
        self.declare_parameter('sigma', FROM_SCENARIO, d(
            description='Measurement noise (m) when a detection has no covariance; 0: '
            'scenario', floating_point_range=float_range(0.0, 10.0), read_only=True))
        self.declare_parameter('gate', 13.8, d(
            description='Chi-square fit gate, 2 dof (13.8: 99.9 %)',
            floating_point_range=float_range(1.0, 100.0), read_only=True))
        self.declare_parameter('event_gap', 1.0, d(
            description="A sensor's detections further apart (s) are separate events",
            floating_point_range=float_range(0.01, 60.0), read_only=True))
        self.declare_parameter('min_detections', 5, d(
            description='Detections an event needs to count',
            integer_range=int_range(1, 1000), read_only=True))
        self.declare_parameter('tentative_timeout', 2.0, d(
            description='A track with fewer detections than min_detections dies after this '
            'long without one (s)', floating_point_range=float_range(0.01, 600.0), read_only=True))
        self.declare_parameter('exit_margin', 1.0, d(
            description='A track is deleted this long (s) after its line left S',
            floating_point_range=float_range(0.0, 600.0), read_only=True))
        self.declare_parameter('publish_rate', 10.0, d(
            description='Track updates per simulated second',
            floating_point_range=float_range(0.1, 1000.0), read_only=True))
        self.declare_parameter('lockstep', False, d(
            description='Update on the steps the sim finished (sim/step_done), then say so '
            '(tracker/step_done), instead of on a timer', read_only=True))

        sc = load_scenario(self.get_parameter('scenario').value)
        p = self.get_parameter
        overrides = {name: p(name).value for name in (
            'gate', 'event_gap', 'min_detections', 'tentative_timeout', 'exit_margin')}
        # 0, these parameters' default, keeps the scenario's value.
        overrides.update({name: p(name).value for name in ('k_confirm', 'v_max', 'sigma')
                          if p(name).value})
        config = TrackerConfig.for_scenario(sc, **overrides)
        self.tracker = Tracker(config, sc.boundary)
        self._pending = []
        self._announced: dict[int, str] = {}
        self._partial_pub = self.create_publisher(Odometry, names.TRACKS_PARTIAL,
                                                  qos.SENSOR_STREAM)
        self._confirmed_pub = self.create_publisher(Odometry, names.TRACKS_CONFIRMED,
                                                    qos.SENSOR_STREAM)
        self._marker_pub = self.create_publisher(MarkerArray, names.TRACK_MARKERS,
                                                 qos.SENSOR_STREAM)
        self._events_pub = self.create_publisher(Int32MultiArray, names.TRACK_EVENTS,
                                                 qos.SENSOR_STREAM)
        self.gate = None
        if p('lockstep').value:
            self.gate = StepGate(self, names.SIM_STEP_DONE, names.TRACKER_STEP_DONE,
                                 self._on_step)
            self._cadence = Cadence(1.0 / p('publish_rate').value)
        counted = counted_by(self.gate)
        for i in range(len(sc.pursuers)):
            self.create_subscription(
                PoseWithCovarianceStamped, names.pursuer_topic(i, names.DETECTIONS),
                counted(partial(self._on_detection, i)), qos.SENSOR_STREAM)
        if self.gate is None:
            self.create_timer(1.0 / p('publish_rate').value, self._on_timer)
        self.get_logger().info(f'{len(sc.pursuers)} sensors, k = {config.k_confirm}, '
                               f'v_max {config.v_max:g} m/s, sigma {config.sigma:g} m')

    def _on_detection(self, sensor: int, msg: PoseWithCovarianceStamped) -> None:
        self._pending.append(cv.detection_from_msg(msg, sensor))

    def _on_step(self, t: float) -> None:
        if self._cadence.due(t):
            self._update(t)

    def _on_timer(self) -> None:
        self._update(self.get_clock().now().nanoseconds * 1e-9)

    def _update(self, now: float) -> None:
        ready = [d for d in self._pending if d.stamp <= now + 1e-9]
        self._pending = [d for d in self._pending if d.stamp > now + 1e-9]
        self.tracker.process(ready)
        for gone in self.tracker.prune(now):
            if gone.track_id in self._announced:
                self.get_logger().info(f'track_{gone.track_id} deleted (left S or lost)')
        markers = MarkerArray()
        clear = Marker()
        clear.action = Marker.DELETEALL
        markers.markers.append(clear)
        for status, pub in ((PARTIAL, self._partial_pub), (CONFIRMED, self._confirmed_pub)):
            for track in self.tracker.by_status(status):
                pub.publish(cv.track_to_msg(track.estimate(now)))
                if self._announced.get(track.track_id) != status:
                    self._announced[track.track_id] = status
                    self.get_logger().info(
                        f'track_{track.track_id} {status}: {track.event_count()} of '
                        f'{self.tracker.config.k_confirm} events at t={now:.2f} s')
                markers.markers += self._markers(track, status, now)
        self._marker_pub.publish(markers)
        self._events_pub.publish(cv.events_to_msg({
            t.track_id: t.event_count() for t in self.tracker.tracks.values()
            if self.tracker.status(t) != TENTATIVE}))

    def _markers(self, track, status: str, now: float) -> list[Marker]:
        hyp = track.hypothesis(now, self.tracker.boundary)
        colour = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.9) if status == CONFIRMED else \
            ColorRGBA(r=1.0, g=0.6, b=0.0, a=0.9)
        out = []
        if hyp is not None:
            line = Marker()
            line.header.frame_id, line.header.stamp = names.MAP_FRAME, cv.time_to_msg(now)
            line.ns, line.id, line.type = 'hypotheses', track.track_id, Marker.LINE_STRIP
            line.pose.orientation.w = 1.0
            line.scale.x = max(2.0 * hyp[1], 0.02)
            line.color = ColorRGBA(r=colour.r, g=colour.g, b=colour.b, a=0.35)
            line.points = [Point(x=float(x), y=float(y)) for x, y in hyp[0]]
            out.append(line)
        label = Marker()
        label.header.frame_id, label.header.stamp = names.MAP_FRAME, cv.time_to_msg(now)
        label.ns, label.id, label.type = 'track_labels', track.track_id, Marker.TEXT_VIEW_FACING
        est = track.estimate(now)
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
