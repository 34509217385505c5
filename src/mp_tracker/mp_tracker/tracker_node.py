"""The ``tracker`` node: every sensor's detections in, partial and confirmed tracks out.

The node is the tracker stage (:mod:`mp_tracker.stage`) bound to its topics
(:mod:`mp_tracker.ports`: the track layout is described there), its parameters declared from
:class:`~mp_tracker.stage.TrackerStageConfig`, and the lockstep gate: in lockstep it updates
on the steps the sim finished (``sim/step_done``) and then says so (``tracker/step_done``).
Free-running, it updates once the detections that arrived are all of their sampling
instant's: as soon as the sim's step notices (``sim/step_done``, which the sim publishes
after each step's state in either mode) of every step up to theirs list no more of them
than were taken, or else ``arrival_settle`` wall seconds after the first arrived
(detections from a source that publishes no notice); not at the next tick of its
``update_rate`` timer, which then only serves the instants that brought no detection (half
a period late, so that it never takes an instant whose detections are still on their way):
a detection's track is out within milliseconds instead of up to a period later. The
hypothesised rest of each line is drawn in ``markers/tracks`` (a band per hypothesis, a
label ``track_<id>: l/k``).
"""

from collections import Counter
from dataclasses import dataclass
import math
import sys
from typing import Optional

from geometry_msgs.msg import Point
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.config import param, StageConfig
from mp_msgs_py.hypothesis import hypothesis_band
from mp_msgs_py.lockstep import counted_by, notice_subscription, parse_manifest, StepGate
from mp_msgs_py.nodes import keep_clock, run
from mp_msgs_py.parameters import declare_config
from mp_msgs_py.ports import connect
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_tracker.ports import TrackerPorts
from mp_tracker.stage import TrackerStageConfig
from mp_tracker.tracker import CONFIRMED, PARTIAL


@dataclass(frozen=True)
class TrackerNodeConfig(StageConfig):
    """When the free-running ``tracker`` node updates (its transport, not the tracker)."""

    arrival_settle: float = param(
        0.002, 'Free-running: wall seconds after detections arrive to update on them (the '
        "rest of their sampling instant's burst arrives meanwhile), at most: sooner once "
        "the sim's step notice lists no more than were taken; 0: only on the update_rate "
        'timer, up to a period later. Unused in lockstep', unit='s', low=0.0, high=1.0)


MAX_LISTED_STEPS = 100
"""Notices whose detections are still awaited, at most (more: a source that lost them)."""


class TrackerNode(Node):
    """Associates detections into tracks and publishes them by status."""

    def __init__(self, **kwargs):
        super().__init__('tracker', **kwargs)
        keep_clock(self)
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
        self.cfg = declare_config(self, TrackerNodeConfig)
        self._drawing: Optional[float] = None
        self._period = 1.0 / config.update_rate
        self._last_t = 0.0
        self._settle = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        on_arrival = self.gate is None and self.cfg.arrival_settle > 0.0
        self._io = connect(self, self.ports, counted_by(self.gate),
                           on_taken=self._on_detection if on_arrival else None)
        # The detections each notice lists (by its step's stamp, then topic) whose step no
        # update has served yet.
        self._listed: dict[float, Counter] = {}
        self._noticed = -math.inf  # the newest notice's stamp
        self._served = -math.inf  # the newest detection's stamp at the last update
        if on_arrival:
            notice_subscription(self, names.SIM_STEP_DONE, self._on_sim_step)
        if self.gate is not None:
            self.gate.count_outputs(self._io.published)
        self._marker_pub = self.create_publisher(MarkerArray, names.TRACK_MARKERS,
                                                 qos.SENSOR_STREAM)
        if self.gate is None:
            self.create_timer(self._period, self._on_timer)
        core = self.tracker.config
        self.get_logger().info(f'{len(sc.pursuers)} sensors, k = {core.k_confirm}, '
                               f'v_max {core.v_max:g} m/s, sigma {core.sigma:g} m')

    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.cfg.arrival_settle <= 0.0:
            self._free_step(now)
        elif self._settle is None:
            # Updating on arrival: the tick serves an instant half a period back, which
            # brought no detection (else its update ran), rather than the instant now,
            # whose detections may still be on their way (they come after /clock).
            self._free_step(now - 0.5 * self._period)

    def _on_detection(self, topic: str) -> None:
        # Detections only: a capture ends a track at the next update, whenever it comes.
        if not topic.endswith(names.DETECTIONS):
            return
        if self._settle is None:
            timer = None

            def on_settle() -> None:
                # A dispatch already queued when the timer was cancelled is not this one's.
                if timer is not None and timer is self._settle:
                    self._on_settled()
            timer = self._settle = self.create_timer(self.cfg.arrival_settle, on_settle,
                                                     clock=self._steady)
        self._update_if_complete()

    def _on_sim_step(self, msg: Header) -> None:
        t = cv.time_from_msg(msg.stamp)
        if t == self._noticed:
            return  # a repeated notice: listed already
        if t < self._noticed:
            # Time went back (the sim restarted): what was listed is of the run before.
            self._served = -math.inf
            self._listed.clear()
        self._noticed = t
        listed = Counter({topic: n for topic, n in parse_manifest(msg.frame_id).items()
                          if topic.endswith(names.DETECTIONS)})
        # A step already updated on (its settle ran out first) adds nothing to wait for: a
        # straggler of it is updated on at once.
        if listed and t > self._served and len(self._listed) < MAX_LISTED_STEPS:
            self._listed[t] = listed
        self._update_if_complete()

    def _update_if_complete(self) -> None:
        # Every detection taken is of a step noticed, and every step noticed up to the
        # newest of them has all the detections its notice lists.
        if self._settle is None:
            return
        pending = self.ports.pending_steps()
        newest = max(pending, default=None)
        if newest is None or newest > self._noticed:
            return
        for t, listed in self._listed.items():
            if t <= newest:
                have = pending.get(t, Counter())
                if any(have[topic] < n for topic, n in listed.items()):
                    return
        self._on_settled()

    def _on_settled(self) -> None:
        # Cancelled first: destroying alone leaves a dispatch already queued (EventsExecutor).
        self._settle.cancel()
        self.destroy_timer(self._settle)
        self._settle = None
        newest = self.ports.newest_pending
        if newest is not None:
            self._served = max(self._served, newest)
            # What is still missing of these steps (lost, or sent before this node was
            # matched) is not waited for again; later steps' lists stay.
            self._listed = {t: c for t, c in self._listed.items() if t > newest}
        now = self.get_clock().now().nanoseconds * 1e-9
        self._free_step(now if newest is None else max(now, newest))

    def _free_step(self, t: float) -> None:
        # Never back in time: an arrival's update may run ahead of the clock.
        self._last_t = max(t, self._last_t)
        self._on_step(self._last_t)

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
