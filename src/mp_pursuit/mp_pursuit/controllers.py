"""Unicycle controllers: interception, target tracking, waypoint following, baselines.

All return ``(v, w)`` within the bounds; none keeps state between calls (the pursuit node
keeps what little it needs), so each can be tested by stepping the simulator's world core.
A target is a :class:`~mp_msgs_py.domain.ConstantVelocity` point whose ``(x, y)`` is its
position now.
"""

from dataclasses import dataclass
import math
from typing import Sequence

from mp_msgs_py.domain import ConstantVelocity, wrap_angle as wrap
from mp_pursuit.intercept import Interception, solve, Status


@dataclass(frozen=True)
class Limits:
    """Input bounds of the unicycle and the control period."""

    v_max: float
    w_max: float
    dt: float


def _clip(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


def track_target(x: float, y: float, theta: float, target: ConstantVelocity, limits: Limits,
                 kx: float = 1.0, ky: float = 4.0, k_theta: float = 2.0) -> tuple[float, float]:
    """Kanayama's tracking law on the target's trajectory (reference: its pose and speed).

    Once close, this keeps the pursuer on the target (it matches the target's velocity and
    drives the along-track, cross-track and heading errors to zero), so the capture holds
    for the whole capture timeframe instead of a pass-by.
    """
    speed = math.hypot(target.vx, target.vy)
    ref_theta = math.atan2(target.vy, target.vx) if speed > 1e-9 else \
        math.atan2(target.y - y, target.x - x)
    dx, dy = target.x - x, target.y - y
    ex = math.cos(theta) * dx + math.sin(theta) * dy
    ey = -math.sin(theta) * dx + math.cos(theta) * dy
    et = wrap(ref_theta - theta)
    v = speed * math.cos(et) + kx * ex
    w = speed * (ky * ey + k_theta * math.sin(et)) + (k_theta * math.sin(et) if speed < 1e-9
                                                     else 0.0)
    return _clip(v, limits.v_max), _clip(w, limits.w_max)


def intercept_command(x: float, y: float, theta: float, target: ConstantVelocity,
                      limits: Limits, horizon: float, handover: float,
                      k_heading: float = 4.0) -> tuple[float, float, Interception]:
    """Return ``(v, w, solution)``: follow the minimal-time interception path.

    The path is re-solved at every call from the current estimate (receding horizon). On the
    arc the pursuer drives at v_max turning at w_max; once less than one step of turning is
    left it steers at the interception point (heading feedback), slowing down if it would
    arrive before the target. Within ``handover`` metres, and when no interception can be
    proven (the solution's status says why), it uses :func:`track_target`.
    """
    if math.hypot(target.x - x, target.y - y) <= handover:
        v, w = track_target(x, y, theta, target, limits)
        return v, w, Interception(Status.ALREADY_THERE, 0.0, target.x, target.y)
    sol = solve(x, y, theta, limits.v_max, limits.w_max, target.x, target.y, target.vx,
                target.vy, horizon)
    if sol.status is not Status.OK:
        # No interception can be proven (the target beside the pursuer, inside its turning
        # circle, or about to leave): chase it with the tracking law all the same.
        v, w = track_target(x, y, theta, target, limits)
        return v, w, sol
    if sol.psi > limits.w_max * limits.dt:
        return limits.v_max, sol.turn * limits.w_max, sol
    err = wrap(math.atan2(sol.y - y, sol.x - x) - theta)
    v = min(limits.v_max, sol.length / max(sol.time, 1e-9))  # arrive with the target
    return v, _clip(k_heading * err, limits.w_max), sol


def follow_waypoints(x: float, y: float, theta: float, waypoints: Sequence[Sequence[float]],
                     limits: Limits, tolerance: float = 0.05,
                     k_heading: float = 3.0) -> tuple[float, float, int]:
    """Return ``(v, w, reached)``: drive to the first waypoint not yet within ``tolerance``.

    ``reached`` counts the waypoints already reached (the caller drops them). The robot turns
    on the spot when the waypoint is more than 45 degrees off and slows down near it, so it
    stays close to the straight segments between waypoints (which lie in the free space).
    """
    reached = 0
    while reached < len(waypoints) and math.hypot(waypoints[reached][0] - x,
                                                  waypoints[reached][1] - y) <= tolerance:
        reached += 1
    if reached == len(waypoints):
        return 0.0, 0.0, reached
    gx, gy = waypoints[reached]
    dist = math.hypot(gx - x, gy - y)
    err = wrap(math.atan2(gy - y, gx - x) - theta)
    w = _clip(k_heading * err, limits.w_max)
    if abs(err) > math.pi / 4:
        return 0.0, w, reached
    v = min(limits.v_max, dist / limits.dt) * math.cos(err) if len(waypoints) - reached == 1 \
        else limits.v_max * math.cos(err)
    return max(0.0, min(limits.v_max, v)), w, reached


def pure_pursuit(x: float, y: float, theta: float, target: ConstantVelocity, limits: Limits,
                 k_heading: float = 4.0) -> tuple[float, float]:
    """Baseline: full speed, steer at the target's current position."""
    err = wrap(math.atan2(target.y - y, target.x - x) - theta)
    return limits.v_max, _clip(k_heading * err, limits.w_max)


def proportional_navigation(x: float, y: float, theta: float, target: ConstantVelocity,
                            limits: Limits, gain: float = 3.0) -> tuple[float, float]:
    """Baseline: full speed, turn rate N times the line-of-sight rate (plus aim at start)."""
    dx, dy = target.x - x, target.y - y
    r2 = max(dx * dx + dy * dy, 1e-12)
    vx, vy = target.vx - limits.v_max * math.cos(theta), target.vy - limits.v_max * math.sin(
        theta)
    los_rate = (dx * vy - dy * vx) / r2
    err = wrap(math.atan2(dy, dx) - theta)
    bias = 2.0 * err if abs(err) > math.pi / 2 else 0.0  # turn round first if it is behind
    return limits.v_max, _clip(gain * los_rate + bias, limits.w_max)
