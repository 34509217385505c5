"""One pursuer's lower-level controller: from its plan, target and the tracks to a command.

ROS-free: the pursuit node (and the in-process runner) feed it what arrives (plan, target,
track estimates, the other robots' poses) and ask for a :meth:`Pursuer.command` at a
time. Assigned a target, it intercepts that track on the minimal-time path (re-solved
every step), going around obstacles (a visibility-graph route) when the straight part would
cross one, and tracks it once close; otherwise it follows its plan. It never drives forward
out of C_free or into another robot: it steers to the clear heading nearest its goal's
direction, and rotates in place when boxed in.
"""

import dataclasses
from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from mp_msgs_py import names
from mp_msgs_py.config import param, StageConfig
from mp_msgs_py.domain import TrackEstimate, UnicycleState, wrap_angle
from mp_msgs_py.scenario import PursuerSpec
from mp_msgs_py.workspace import exit_time, free_space
from mp_pursuit.controllers import (
    follow_waypoints,
    intercept_command,
    Limits,
    pure_pursuit,
    track_target,
)
from mp_pursuit.detour import DetourPlanner, shared_planner
from mp_pursuit.intercept import path_points, Status

SEPARATION = 0.15
"""Clearance (m) kept between platforms, beyond their radii."""
INSIDE_MARGIN = 0.02
"""How far inside C_free (m) the point nearest an outside goal is taken."""
NEAR_HYSTERESIS = 0.1
"""How much nearer (m) another point of C_free must be to an outside goal than the one
driven to, to switch: a goal near the middle of an obstacle, jittered by the estimate,
would otherwise flip the robot from side to side every step."""


@dataclass(frozen=True)
class PursuitConfig(StageConfig):
    """Parameters of the pursuit stage (the ``pursuit`` node's, one to one)."""

    control_rate: float = param(
        0.0, "Commands per simulated second when running free; 0 takes the scenario's step "
        '(one command per step, as in lockstep, where each odometry is answered)', unit='Hz',
        low=0.0, high=1000.0)
    odom_timeout: float = param(
        0.5, 'Stop when the odometry is older than this (sim time; also wall seconds without '
        'any odometry)', unit='s', low=0.01, high=60.0, read_only=False)
    plan_timeout: float = param(30.0, 'Ignore a plan older than this', unit='s', low=0.1,
                                high=3600.0, read_only=False)
    track_timeout: float = param(2.0, 'Stop pursuing a track not updated for this long',
                                 unit='s', low=0.05, high=600.0, read_only=False)
    handover: float = param(0.5, 'Distance below which the pursuer tracks the target directly',
                            unit='m', low=0.0, high=5.0, read_only=False)
    waypoint_tolerance: float = param(0.1, 'Distance at which a waypoint counts as reached',
                                      unit='m', low=0.01, high=5.0, read_only=False)
    predict_pose: bool = param(
        True, 'Drive on the odometry carried forward to now with the commands sent since its '
        'stamp (dead reckoning: a late odometry, delayed or reordered, is not taken for the '
        'present pose); in lockstep every odometry is of the step it answers, so nothing '
        'changes', read_only=False)
    law: str = param(
        'intercept', 'How a target is chased: intercept (the minimal-time interception path, '
        're-solved every step) or pure_pursuit (full speed at where the track is now, around '
        'obstacles: the greedy baseline); both track the target within handover',
        choices=('intercept', 'pure_pursuit'))
    blocked_goal: str = param(
        'nearest_free', 'Where to drive when the point to reach (the interception point, or '
        'the track for pure_pursuit) is outside C_free, in an obstacle or its margin: '
        'nearest_free (the point of C_free nearest to it, there to meet the target as it '
        'comes out) or wait (stand until it is in C_free again); the paper leaves this open',
        choices=('wait', 'nearest_free'), read_only=False)

    def period(self, step: float) -> float:
        """Return the time one command is applied for, given the scenario's ``step``."""
        return 1.0 / self.control_rate if self.control_rate > 0.0 else step


@dataclass
class Command:
    """A velocity command, and why or how it was chosen."""

    v: float
    w: float
    stopped: str = ''
    """Why the robot was stopped (empty when it was not)."""
    intercept: Optional[tuple[float, float, list]] = None
    """The planned interception point and the path to it, when pursuing (the path ends at
    the point of C_free driven to instead when the interception point is outside it)."""
    warning: str = ''


class Pursuer:
    """The controller of one pursuer."""

    def __init__(self, spec: PursuerSpec, boundary: Sequence[Sequence[float]],
                 obstacles: Sequence, config: PursuitConfig, period: float):
        self.spec = spec
        self.config = config
        self.period = period
        """How long one command is applied (s): the model step of its predictions."""
        self._boundary = boundary
        self._free = free_space(boundary, obstacles, spec.platform_radius)
        self._workspace = Polygon(boundary)
        # Prepared once; asked through shapely's functions (the same GEOS predicates as
        # the geometry classes' methods, without their overhead: several per command).
        shapely.prepare(self._free)
        shapely.prepare(self._workspace)
        self._detours: Optional[DetourPlanner] = None  # built on the first detour
        # C_free shrunk by INSIDE_MARGIN, by part (built when first needed), and the point
        # of it driven to for a goal outside C_free (blocked_goal: nearest_free).
        self._inner_parts: Optional[list[BaseGeometry]] = None
        self._held: Optional[tuple[float, float]] = None
        self.plan: list[tuple[float, float]] = []
        self._plan_stamp = -math.inf
        self.target = names.NO_TARGET
        self.tracks: dict[int, TrackEstimate] = {}
        self.others: dict[int, tuple[float, float, float]] = {}  # j -> (x, y, radius)
        self._goal: Optional[tuple[float, float]] = None  # where the robot wants to go now

    @property
    def limits(self) -> Limits:
        """Speed limits and control period."""
        return Limits(self.spec.v_max, self.spec.w_max, self.period)

    def set_plan(self, stamp: float, waypoints: Sequence[tuple[float, float]]) -> None:
        """Replace the plan (followed when there is no target)."""
        self._plan_stamp, self.plan = stamp, list(waypoints)

    def set_track(self, track: TrackEstimate) -> None:
        """Record a confirmed track's estimate."""
        self.tracks[track.track_id] = track

    def set_other(self, index: int, x: float, y: float, radius: float) -> None:
        """Record another robot's platform, an obstacle to avoid."""
        self.others[index] = (x, y, radius)

    def command(self, now: float, stamp: float, s: UnicycleState) -> Command:
        """Return the command at ``now`` for the state ``s`` measured at ``stamp``."""
        cfg = self.config
        # A track older than track_timeout is never pursued (_pursue): forgotten, so that a
        # long run does not keep every track it ever saw.
        for tid in [tid for tid, tr in self.tracks.items() if now - tr.stamp > cfg.track_timeout]:
            del self.tracks[tid]
        if now - stamp > cfg.odom_timeout:
            return Command(0.0, 0.0, stopped=f'odometry {now - stamp:.2f} s old')
        self._goal = None
        out = Command(0.0, 0.0)
        if self.target != names.NO_TARGET:
            out = self._pursue(now, s)
            if out.stopped:
                return out
        elif self.plan and now - self._plan_stamp <= cfg.plan_timeout:
            out.v, out.w, reached = follow_waypoints(s.x, s.y, s.theta, self.plan, self.limits,
                                                     cfg.waypoint_tolerance)
            self.plan = self.plan[reached:]
            self._goal = self.plan[0] if self.plan else None
        if out.v > 0.0 and not self._safe(s, out.v, out.w):
            out.v, out.w = self._avoid(s, out.v, out.w)
        elif out.v < 0.0 and not self._safe(s, out.v, out.w):
            out.v = 0.0  # the tracking law backs up: never into an obstacle or a robot
        return out

    def _safe(self, s: UnicycleState, v: float, w: float,
              heading: Optional[float] = None) -> bool:
        """Return whether the next steps keep the platform in C_free and off other robots.

        The path checked is the arc the command drives, step by step (its chords), not one
        chord over all the steps: a turn away from an edge takes effect slowly, and a chord
        at the mean heading of four steps cut a robot 0.3 mm from S's edge into it.
        """
        dt = self.period
        points = [(s.x, s.y)]
        x, y = s.x, s.y
        for k in range(4):
            h = s.theta + w * dt * (k + 0.5) if heading is None else heading
            x, y = x + v * dt * math.cos(h), y + v * dt * math.sin(h)
            points.append((x, y))
        if not self._stays_free(points):
            return False
        need = self.spec.platform_radius + SEPARATION
        for ox, oy, r in self.others.values():
            gap = math.hypot(x - ox, y - oy)
            if gap < need + r and gap < math.hypot(s.x - ox, s.y - oy):
                return False  # closer than allowed, and closing in
        return True

    def _stays_free(self, points: Sequence[tuple[float, float]]) -> bool:
        """Return whether the polyline through ``points`` stays in C_free."""
        return bool(shapely.covers(self._free, shapely.linestrings(points)))

    def _avoid(self, s: UnicycleState, v: float, w: float) -> tuple[float, float]:
        """Steer to the clear heading nearest the goal's direction; rotate if none is clear.

        The candidates are measured from the goal's direction in the map frame (not from the
        robot's heading), so the choice stays the same while the robot turns towards it.
        """
        wanted = math.atan2(self._goal[1] - s.y, self._goal[0] - s.x) if self._goal \
            else s.theta + 0.5 * w * 4.0 * self.period
        v = max(v, 0.5 * self.spec.v_max)  # probe far enough to judge a heading
        for offset in (0.0, 0.5, -0.5, 1.0, -1.0, 1.5, -1.5, 2.0, -2.0, 2.6, -2.6, math.pi):
            heading = wanted + offset
            if self._safe(s, v, 0.0, heading):
                err = wrap_angle(heading - s.theta)
                turn = max(-self.spec.w_max, min(self.spec.w_max, 3.0 * err))
                forward = v * math.cos(err) if abs(err) < math.pi / 4 else 0.0
                # The robot moves along its current heading while it turns: check that.
                return (forward if self._safe(s, forward, turn) else 0.0), turn
        # Boxed in: rotate (a rotation never moves the platform) until a heading clears.
        return 0.0, math.copysign(self.spec.w_max, w if w else 1.0)

    def _pursue(self, now: float, s: UnicycleState) -> Command:
        track = self.tracks.get(self.target)
        if track is None or now - track.stamp > self.config.track_timeout:
            return Command(0.0, 0.0, stopped=f'no fresh estimate of track {self.target}')
        x, y = track.at(now)
        self._goal = (x, y)
        est = dataclasses.replace(track, stamp=now, x=x, y=y)
        if self.config.law == 'pure_pursuit':
            return self._pure_pursuit(s, est)
        horizon = exit_time(self._boundary, x, y, track.vx, track.vy) if \
            shapely.covers(self._workspace, shapely.points(x, y)) else 0.0
        v, w, sol = intercept_command(s.x, s.y, s.theta, est, self.limits, horizon,
                                      self.config.handover)
        out = Command(v, w)
        if sol.status is Status.OK:
            path = path_points(s.x, s.y, s.theta, self.spec.v_max, self.spec.w_max, sol)
            if not self._stays_free(path):
                out.v, out.w, path = self._detour(s, (sol.x, sol.y))
            out.intercept = (sol.x, sol.y, path)
        elif sol.status is not Status.ALREADY_THERE:
            out.warning = (f'track {self.target}: no interception can be proven '
                           f'({sol.status.value}): tracking it')
        return out

    def _pure_pursuit(self, s: UnicycleState, est) -> Command:
        """Chase with the greedy baseline's law: full speed at the track, around obstacles.

        Within ``handover`` it tracks the target as the interception law does, so that a
        capture holds for the capture timeframe instead of passing by.
        """
        if math.hypot(est.x - s.x, est.y - s.y) <= self.config.handover:
            return Command(*track_target(s.x, s.y, s.theta, est, self.limits))
        if not self._stays_free([(s.x, s.y), (est.x, est.y)]):
            v, w, path = self._detour(s, (est.x, est.y))
            return Command(v, w, intercept=(est.x, est.y, path))
        v, w = pure_pursuit(s.x, s.y, s.theta, est, self.limits)
        return Command(v, w, intercept=(est.x, est.y, [(s.x, s.y), (est.x, est.y)]))

    def _near_points(self, goal: tuple[float, float]) -> list[tuple[float, float]]:
        """Return points of C_free to drive to instead of ``goal``, in order (none if inside).

        The nearest point of each part of C_free, nearest first (a part the robot cannot
        reach has no route: the next is tried), each taken a little inside
        (``INSIDE_MARGIN``) so that the route's last leg is not judged on the boundary's
        rounding. The point driven to last comes first while it is at most
        ``NEAR_HYSTERESIS`` farther from the goal than the nearest.
        """
        point = shapely.points(goal)
        if shapely.covers(self._free, point):
            self._held = None
            return []
        if self._inner_parts is None:
            inner = self._free.buffer(-INSIDE_MARGIN)
            self._inner_parts = list(shapely.get_parts(inner if not inner.is_empty
                                                       else self._free))
            shapely.prepare(self._inner_parts)
        lines = shapely.shortest_line(self._inner_parts, point)  # from each part to goal
        dist = shapely.length(lines)
        order = np.argsort(dist, kind='stable')
        ends = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 0]
        out = [(float(ends[k, 0]), float(ends[k, 1])) for k in order]
        held = self._held
        if held is not None and math.dist(held, goal) <= dist[order[0]] + NEAR_HYSTERESIS:
            out.insert(0, held)
        return out

    def _detour(self, s: UnicycleState, goal) -> tuple[float, float, list]:
        """Go around obstacles: the shortest route to the goal in C_free, off the robots."""
        if self._detours is None:
            self._detours = shared_planner(self._free)
        # Not between two robots either: a gap the platforms cannot pass is no route.
        need = self.spec.platform_radius + SEPARATION
        blocked = [(x, y, need + r) for x, y, r in self.others.values()]
        route = self._detours.route((s.x, s.y), goal, blocked)
        if route is None and self.config.blocked_goal == 'nearest_free':
            for near in self._near_points(goal):
                route = self._detours.route((s.x, s.y), near, blocked)
                if route is not None:
                    self._held = near
                    break
        if route is None:
            return 0.0, 0.0, [(s.x, s.y)]
        self._goal = route[0]  # what avoidance steers towards, too
        v, w, _ = follow_waypoints(s.x, s.y, s.theta, route, self.limits)
        return v, w, [(s.x, s.y), *route]
