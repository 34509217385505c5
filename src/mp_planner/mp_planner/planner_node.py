"""The ``planner`` node: the upper-level controller of the paper, for every pursuer.

At ``replan_rate`` (sim time) it assigns pursuers to confirmed tracks (shortest predicted
interception, one per target, until capture or loss) and gives every other pursuer its
maximum-reward channel over the cells (observation of hypothesised tracks, one observer
per track, not one whose disc already covers the track: that would extend the current
event; coverage gain; distance). A partial track is hypothesised once it has
``hypothesis_events`` events. Per pursuer it publishes ``plan`` (nav_msgs/Path), ``mode``
(std_msgs/String: detect, observe, pursue) and ``target`` (std_msgs/Int32, -1: none).
"""

import dataclasses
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
from mp_msgs_py.nodes import float_range, int_range, run
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario
from mp_planner.assignment import (
    hypothesis_of,
    pick_pursuer,
    plan_free_pursuers,
    PursuerInfo,
    seen_by,
)
from mp_planner.channel import Weights
from mp_planner.cspace import free_space


class PlannerNode(Node):
    """Decides every pursuer's mode, target and plan."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        d = ParameterDescriptor
        self.declare_parameter('scenario', DEFAULT_SCENARIO, d(
            description='Scenario file, or the name of a shipped scenario', read_only=True))
        self.declare_parameter('replan_rate', 1.0, d(
            description='Replans per simulated second',
            floating_point_range=float_range(0.01, 100.0), read_only=True))
        self.declare_parameter('hypothesis_events', 2, d(
            description='Events after which a partial track is hypothesised (observed)',
            integer_range=int_range(1, 100)))
        self.declare_parameter('track_timeout', 1.5, d(
            description='A track not updated for this long (s) is forgotten',
            floating_point_range=float_range(0.1, 600.0)))
        sc = load_scenario(self.get_parameter('scenario').value)
        self.scenario = sc
        self._weights = Weights(sc.w1, sc.w2, sc.w3)
        rho = max(p.platform_radius for p in sc.pursuers)
        self._free = free_space(sc.boundary, sc.obstacles, rho)
        self._poses: dict[int, tuple] = {}
        self._partial: dict[int, object] = {}
        self._confirmed: dict[int, object] = {}
        self._events: dict[int, int] = {}
        self.assigned: dict[int, int] = {}  # pursuer -> track it pursues
        self._observing: dict[int, tuple[int, int]] = {}  # pursuer -> (track, events then)
        self._captured: set[int] = set()
        self._modes: dict[int, str] = {}
        self._targets: dict[int, int] = {}
        self.replans = 0
        n = len(sc.pursuers)
        self._plan_pubs = [self.create_publisher(Path, names.pursuer_topic(i, names.PLAN),
                                                 qos.LATCHED_STATE) for i in range(n)]
        self._mode_pubs = [self.create_publisher(String, names.pursuer_topic(i, names.MODE),
                                                 qos.LATCHED_STATE) for i in range(n)]
        self._target_pubs = [self.create_publisher(
            Int32, names.pursuer_topic(i, names.TARGET), qos.LATCHED_STATE) for i in range(n)]
        self._marker_pub = self.create_publisher(MarkerArray, names.PLAN_MARKERS,
                                                 qos.SENSOR_STREAM)
        for i in range(n):
            self.create_subscription(Odometry, names.pursuer_topic(i, names.ODOM),
                                     partial(self._on_odom, i), qos.SENSOR_STREAM)
            self.create_subscription(Odometry, names.pursuer_topic(i, names.CAPTURES),
                                     partial(self._on_capture, i), qos.EVENTS)
        self.create_subscription(Odometry, names.TRACKS_PARTIAL,
                                 partial(self._on_track, self._partial), qos.SENSOR_STREAM)
        self.create_subscription(Odometry, names.TRACKS_CONFIRMED,
                                 partial(self._on_track, self._confirmed), qos.SENSOR_STREAM)
        self.create_subscription(Int32MultiArray, names.TRACK_EVENTS, self._on_events,
                                 qos.SENSOR_STREAM)
        self.create_timer(1.0 / self.get_parameter('replan_rate').value, self._on_replan)
        for i in range(n):
            self._set_mode(i, 'detect', names.NO_TARGET)

    def _on_odom(self, index: int, msg: Odometry) -> None:
        self._poses[index] = cv.state_from_odometry(msg)[1]

    def _on_capture(self, index: int, msg: Odometry) -> None:
        cap = cv.capture_from_msg(msg, index)
        track = self.assigned.pop(index, None)
        if track is not None:
            self._captured.add(track)
            self.get_logger().info(f'pursuer_{index} captured its target (track_{track}, '
                                   f'target_{cap.target_id}): back to detection')

    def _on_track(self, store: dict, msg: Odometry) -> None:
        track = cv.track_from_msg(msg)
        store[track.track_id] = track
        if store is self._confirmed:
            self._partial.pop(track.track_id, None)

    def _on_events(self, msg: Int32MultiArray) -> None:
        self._events = cv.events_from_msg(msg)

    def _set_mode(self, index: int, mode: str, target: int) -> None:
        if self._modes.get(index) != mode:
            self._modes[index] = mode
            self._mode_pubs[index].publish(String(data=mode))
            self.get_logger().info(f'pursuer_{index}: {mode}'
                                   f'{f" track_{target}" if target >= 0 else ""}')
        if self._targets.get(index) != target:
            self._targets[index] = target
            self._target_pubs[index].publish(Int32(data=target))

    def _on_replan(self) -> None:
        if len(self._poses) < len(self.scenario.pursuers):
            return
        start = time.perf_counter()
        now = self.get_clock().now().nanoseconds * 1e-9
        timeout = self.get_parameter('track_timeout').value
        for store in (self._partial, self._confirmed):
            for tid in [t for t, tr in store.items() if now - tr.stamp > timeout]:
                del store[tid]
        for i, tid in list(self.assigned.items()):
            if tid not in self._confirmed:
                del self.assigned[i]
                self.get_logger().info(f'pursuer_{i}: track_{tid} lost or left S: back to '
                                       'detection')
        info = {i: PursuerInfo(s.x, s.y, s.theta, p.sensor_radius, p.v_max, p.w_max)
                for i, (s, p) in enumerate(zip(
                    [self._poses[i] for i in range(len(self.scenario.pursuers))],
                    self.scenario.pursuers))}
        taken = set(self.assigned.values()) | self._captured
        for tid, track in sorted(self._confirmed.items()):
            if tid in taken:
                continue
            free = {i: p for i, p in info.items() if i not in self.assigned}
            pick = pick_pursuer(_at(track, now), free, self.scenario.boundary)
            if pick is not None:
                self.assigned[pick[0]] = tid
                self.get_logger().info(f'track_{tid} confirmed: pursuer_{pick[0]} pursues it '
                                       f'(predicted interception in {pick[1]:.1f} s)')
        hyps, current = [], []
        for tid, track in sorted(self._partial.items()):
            if self._events.get(tid, 0) >= self.get_parameter('hypothesis_events').value:
                hyp = hypothesis_of(_at(track, now), self.scenario.boundary)
                if hyp is not None:
                    hyps.append(hyp)
                    current.append(_at(track, now))
        free = {i: p for i, p in info.items() if i not in self.assigned}
        # An observer stays committed until its track gains an event, or is confirmed or lost.
        live = {h.track_id for h in hyps}
        self._observing = {i: (tid, n) for i, (tid, n) in self._observing.items()
                           if i in free and tid in live and self._events.get(tid, 0) == n}
        plans = plan_free_pursuers(
            self.scenario.boundary, self._free, free, list(info.values()), hyps,
            self.scenario.k_coverage, self._weights, seen_by(free, current),
            {i: tid for i, (tid, _) in self._observing.items()}) if free else {}
        for i, plan in plans.items():
            if plan.channel.credited and i not in self._observing:
                tid = min(plan.channel.credited)
                self._observing[i] = (tid, self._events.get(tid, 0))
            elif not plan.channel.credited:
                self._observing.pop(i, None)
        markers = MarkerArray()
        clear = Marker()
        clear.action = Marker.DELETEALL
        markers.markers.append(clear)
        for i in info:
            if i in self.assigned:
                self._set_mode(i, 'pursue', self.assigned[i])
                continue
            plan = plans.get(i)
            waypoints = list(plan.waypoints) if plan is not None else []
            self._plan_pubs[i].publish(cv.path_to_msg(now, waypoints))
            mode = 'observe' if plan is not None and plan.channel.credited else 'detect'
            self._set_mode(i, mode, names.NO_TARGET)
            if waypoints:
                markers.markers.append(_plan_marker(now, i, (info[i].x, info[i].y), waypoints))
        self._marker_pub.publish(markers)
        self.replans += 1
        self.get_logger().info(f'replan {self.replans}: {1e3 * (time.perf_counter() - start):.1f}'
                               f' ms, {len(hyps)} hypotheses, {len(self.assigned)} pursuing',
                               throttle_duration_sec=10.0)


def _at(track, t: float):
    """Return the track estimate moved to time ``t`` (its line, covariance as published)."""
    x, y = track.at(t)
    return dataclasses.replace(track, stamp=t, x=x, y=y)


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
