"""Minimal-time interception of a target on a straight line by a unicycle (eq. 20, notes 6).

The pursuer turns on its minimum-radius circle (centre c, radius r = v_max / w_max) until it
faces the interception point delta, then drives straight: ``L(delta) = r psi + sqrt(|c -
delta|^2 - r^2)``, left or right circle, the better of the two. The target is at
``delta(t) = tau_0 + t v_tau``; the pursuer can be there by time t iff ``L(delta(t)) <=
v_max t`` (arriving early it can slow down), so the capture time is the first t with
``g(t) = L(delta(t)) / v_max - t <= 0``.

A point inside one turning circle (L infinite on that side) is reached with the other turn:
the two circles only touch at the pursuer. The gradient of L with respect to delta is a unit
vector (``(L_s e + r e_perp) / d``, ``e`` the unit vector from c to delta), so ``g' = grad L .
v_tau / v_max - 1 < 0`` for a target slower than the pursuer: each turn's g decreases
strictly except where its psi wraps from 2 pi to 0 (delta crossing the line straight
ahead). There the other turn's psi wraps the opposite way at the same length, so the better
of the two is continuous, with jumps only where delta enters a turning circle, which lies
within 2 r of the pursuer. The solver scans that minimum (densely while the target is within
2 r) for the first bracket [a, b] with g(a) > 0 >= g(b), and refines each turn feasible at b
by Newton steps that fall back to bisection when they leave the bracket, to ``tol`` seconds.
"""

from dataclasses import dataclass
from enum import Enum
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

TWO_PI = 2.0 * math.pi
STILL = 1e-12
"""Target speed (m/s) below which the solver treats a target as standing still."""
MAX_SCAN = 1_000_000
"""The most coarse scan points (a horizon over 1000 s at the finest step: never in S)."""


class Status(Enum):
    """How an interception problem ended."""

    OK = 'ok'
    ALREADY_THERE = 'already_there'
    LEAVES_FIRST = 'leaves_first'  # no interception before the target leaves S
    TOO_FAST = 'too_fast'  # the target is not slower than the pursuer: no guarantee


@dataclass(frozen=True)
class Interception:
    """The solution: time, point, turn direction (+1 left, -1 right) and turn angle."""

    status: Status
    time: float = math.inf
    x: float = math.nan
    y: float = math.nan
    turn: int = 0
    psi: float = math.nan
    length: float = math.inf


def turn_centre(x: float, y: float, theta: float, r: float, turn: int) -> tuple[float, float]:
    """Return the centre of the turning circle on side ``turn`` (+1 left, -1 right)."""
    return x - turn * r * math.sin(theta), y + turn * r * math.cos(theta)


def path_length(x: float, y: float, theta: float, r: float, turn: int, px: np.ndarray,
                py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(L, psi)`` of the turn-then-straight path to points (px, py) (inf inside).

    Vectorised over the points; one point (floats) is the solver's refinement step, done with
    the same numpy functions on scalars (the same values) without the arrays' overhead.
    """
    if isinstance(px, float) and isinstance(py, float):
        return _point_length(x, y, theta, r, turn, px, py)
    cx, cy = turn_centre(x, y, theta, r, turn)
    dx, dy = np.asarray(px) - cx, np.asarray(py) - cy
    d = np.hypot(dx, dy)
    straight = np.sqrt(np.maximum(d * d - r * r, 0.0))
    beta = np.arctan2(dy, dx)
    start = theta - turn * 0.5 * math.pi  # angle of the pursuer seen from c
    with np.errstate(invalid='ignore', divide='ignore'):
        touch = beta - turn * np.arccos(np.clip(r / d, -1.0, 1.0))
    psi = np.mod(turn * (touch - start), TWO_PI)
    # Straight ahead is psi = 0, not a full circle: rounding must not pick the long way.
    psi = np.where(psi > TWO_PI - 1e-9, 0.0, psi)
    length = np.where(d >= r, r * psi + straight, np.inf)
    return length, np.where(d >= r, psi, np.nan)


_TURNS = np.array([[1.0], [-1.0]])
"""Both turns as a column: row 0 left, row 1 right."""


def _both_lengths(x: float, y: float, theta: float, r: float, px: np.ndarray,
                  py: np.ndarray) -> np.ndarray:
    """Return L (2, n) of :func:`path_length` to each point, left turn then right.

    The same elementwise operations as two calls of :func:`path_length` (rows of one array
    instead of two: the same values), in half the numpy calls.
    """
    (lx, ly), (rx, ry) = turn_centre(x, y, theta, r, 1), turn_centre(x, y, theta, r, -1)
    return _lengths_at(r, px, py, np.array([[lx], [rx]]), np.array([[ly], [ry]]),
                       np.array([[theta - 0.5 * math.pi], [theta + 0.5 * math.pi]]))


def _lengths_at(r, px, py, cx: np.ndarray, cy: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Return L (2, n) to points (px, py) from the circles (cx, cy), row 0 left, 1 right.

    ``start`` is the pursuer's angle seen from each circle's centre; ``r`` the radius (a
    float, or one per point, as are the other arguments' columns).
    """
    dx, dy = px - cx, py - cy
    d = np.hypot(dx, dy)
    straight = np.sqrt(np.maximum(d * d - r * r, 0.0))
    beta = np.arctan2(dy, dx)
    # Where d >= r, r / max(d, r) is path_length's clipped r / d (at most 1 already); the
    # other points' L is inf whatever their angle, and no division by zero is formed.
    touch = beta - _TURNS * np.arccos(r / np.maximum(d, r))
    psi = np.mod(_TURNS * (touch - start), TWO_PI)
    psi = np.where(psi > TWO_PI - 1e-9, 0.0, psi)
    return np.where(d >= r, r * psi + straight, np.inf)


def _point_length(x: float, y: float, theta: float, r: float, turn: int, px: float,
                  py: float) -> tuple[float, float]:
    cx, cy = turn_centre(x, y, theta, r, turn)
    return _length_from(cx, cy, theta - turn * 0.5 * math.pi, r, turn, px, py)


def _length_from(cx: float, cy: float, start: float, r: float, turn: int, px: float,
                 py: float) -> tuple[float, float]:
    """Return :func:`_point_length` given the circle's centre and the pursuer's angle on it."""
    dx, dy = px - cx, py - cy
    d = np.hypot(dx, dy)
    if not d >= r:  # inside the circle (or not a number): no such path
        return math.inf, math.nan
    # sqrt is correctly rounded and % is numpy's mod (fmod, then the divisor's sign): the
    # same values; arctan2 and arccos stay numpy's (its SIMD ones need not be libm's).
    straight = math.sqrt(max(d * d - r * r, 0.0))
    beta = np.arctan2(dy, dx)
    # d >= r > 0: r / d is in (0, 1], the clip of the vectorised form changes nothing.
    touch = beta - turn * np.arccos(r / d)
    psi = (turn * (touch - start)) % TWO_PI
    if psi > TWO_PI - 1e-9:
        psi = 0.0
    return r * psi + straight, psi


def _gradient(cx, cy, r, turn, px, py) -> tuple[float, float]:
    dx, dy = px - cx, py - cy
    d = math.hypot(dx, dy)
    s = math.sqrt(max(d * d - r * r, 0.0))
    ex, ey = dx / d, dy / d
    return (s * ex - turn * r * ey) / d, (s * ey + turn * r * ex) / d


def _first_root(x, y, theta, r, v, tx, ty, tvx, tvy, horizon, tol, scan_step):
    """Return ``(t, turn)``: the first t with min over both turns of g(t) <= 0."""
    # Scan the better of the two turns: where one turn's psi wraps (delta crossing the line
    # straight ahead) the other's wraps the opposite way at the same length, so the minimum
    # is continuous there and decreases between the rare jumps (delta entering a circle).
    times = _scan_times(x, y, theta, r, tx, ty, tvx, tvy, horizon, scan_step)
    left, right = _both_lengths(x, y, theta, r, tx + tvx * times, ty + tvy * times) / v - times
    return _root_of_scan(x, y, theta, r, v, tx, ty, tvx, tvy, tol, times, left, right)


def _scan_times(x, y, theta, r, tx, ty, tvx, tvy, horizon, scan_step) -> np.ndarray:
    """Return the times :func:`_first_root` scans g at."""
    times = np.concatenate([np.arange(0.0, horizon, scan_step), [horizon]])
    # The circles lie within 2r of the pursuer, so the jumps (and short feasible windows, as
    # when the target runs over the pursuer) happen while the target is that close: sample
    # that stretch densely.
    speed = math.hypot(tvx, tvy)
    # Slower than STILL is standing still here (and speed ** 2 may underflow to 0).
    if speed > STILL:
        t_close = max(0.0, ((x - tx) * tvx + (y - ty) * tvy) / speed ** 2)
        miss = math.hypot(tx + tvx * t_close - x, ty + tvy * t_close - y)
        if miss < 2.0 * r:
            half = math.sqrt(4.0 * r * r - miss * miss) / speed
            lo, hi = max(0.0, t_close - half), min(horizon, t_close + half)
            if hi > lo:
                fine = np.arange(lo, hi, r / (200.0 * speed))
                times = _union(times, fine)
        # Where the target crosses the line straight ahead, L is just the distance along it:
        # a window that can be as short as the target likes, so sample its exact instant.
        hx, hy = math.cos(theta), math.sin(theta)
        rate = hx * tvy - hy * tvx
        if abs(rate) > 1e-15:
            t_cross = -(hx * (ty - y) - hy * (tx - x)) / rate
            if 0.0 < t_cross <= horizon:
                times = _union(times, np.array([t_cross, min(horizon, t_cross + 1e-9)]))
    return times


def _root_of_scan(x, y, theta, r, v, tx, ty, tvx, tvy, tol, times, left, right,
                  first_hit: Optional[int] = None):
    """Return :func:`_first_root` given the scan: g of each turn at ``times``.

    ``first_hit`` is the first index where either g <= 0 (-1: none), if already found.
    """
    def g(t, turn, cx, cy):
        length, _ = _length_from(cx, cy, theta - turn * 0.5 * math.pi, r, turn, tx + tvx * t,
                                 ty + tvy * t)
        return length / v - t

    if first_hit is None:
        hits = np.flatnonzero(np.minimum(left, right) <= 0.0)
        first_hit = int(hits[0]) if len(hits) else -1
    if first_hit < 0:
        return math.inf, 0
    i = first_hit
    if i == 0:
        return 0.0, 1 if left[0] <= right[0] else -1
    a, b = float(times[i - 1]), float(times[i])
    # The scan's g at a and b is the refinement's (one point's L is the vectorised L to the
    # bit), so it is not computed again.
    roots = []
    for turn, values in ((1, left), (-1, right)):
        if values[i] <= 0.0:
            cx, cy = turn_centre(x, y, theta, r, turn)
            roots.append((_refine(lambda t, s=turn, cx=cx, cy=cy: float(g(t, s, cx, cy)), cx,
                                  cy, r, v, turn, tx, ty, tvx, tvy, a, b, tol,
                                  float(values[i - 1]), float(values[i])), turn))
    return min(roots)


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return np.union1d(a, b) of finite times (its sort and mask, without its checks)."""
    out = np.concatenate([a, b])
    out.sort()
    keep = np.empty(len(out), dtype=bool)
    keep[:1] = True
    np.not_equal(out[1:], out[:-1], out=keep[1:])
    return out[keep]


def _refine(g, cx, cy, r, v, turn, tx, ty, tvx, tvy, a, b, tol, ga, gb) -> float:
    """Return the root of g in [a, b] (g(a) = ga > 0 >= g(b) = gb): Newton, bisection."""
    t = b - (b - a) * (0.0 - gb) / (ga - gb) if ga != gb else 0.5 * (a + b)
    for _ in range(100):
        gt = g(t)
        if gt > 0.0:
            a = t
        else:
            b = t
        if b - a < tol:
            break
        gx, gy = _gradient(cx, cy, r, turn, tx + tvx * t, ty + tvy * t)
        slope = (gx * tvx + gy * tvy) / v - 1.0
        step = t - gt / slope if slope < 0.0 else math.nan
        t = step if a < step < b else 0.5 * (a + b)
    return b


def solve(x: float, y: float, theta: float, v_max: float, w_max: float, tx: float,
          ty: float, tvx: float, tvy: float, horizon: float, capture_radius: float = 0.0,
          tol: float = 1e-9) -> Interception:
    """Return the minimal-time interception of target (tx, ty) + t (tvx, tvy), t <= horizon.

    ``horizon`` is when the target leaves S (or any limit); ``capture_radius`` counts a
    target already that close as reached at t = 0.
    """
    problem = Problem(x, y, theta, v_max, w_max, tx, ty, tvx, tvy, horizon, capture_radius, tol)
    early, r, horizon, scan = _prepare(problem)
    if early is not None:
        return early
    best_t, best_turn = _first_root(x, y, theta, r, v_max, tx, ty, tvx, tvy, horizon, tol,
                                    scan)
    return _finish(problem, r, best_t, best_turn)


class Problem(NamedTuple):
    """The arguments of :func:`solve`, for :func:`solve_many`."""

    x: float
    y: float
    theta: float
    v_max: float
    w_max: float
    tx: float
    ty: float
    tvx: float
    tvy: float
    horizon: float
    capture_radius: float = 0.0
    tol: float = 1e-9


def solve_many(problems: Sequence[Problem]) -> list[Interception]:
    """Return ``[solve(*p) for p in problems]``, with every scan evaluated at once.

    An assignment asks for dozens of pairs at a time; their scans' path lengths are one
    set of array operations instead of one per pair (the same elementwise operations on
    the same values: the same solutions, to the bit).
    """
    out: list[Optional[Interception]] = [None] * len(problems)
    scans = []  # (index, r, the times its scan samples)
    for k, p in enumerate(problems):
        early, r, horizon, scan = _prepare(p)
        if early is not None:
            out[k] = early
        else:
            scans.append((k, r, _scan_times(p.x, p.y, p.theta, r, p.tx, p.ty, p.tvx, p.tvy,
                                            horizon, scan)))
    if scans:
        sizes = np.array([len(times) for _, _, times in scans])
        times = np.concatenate([times for _, _, times in scans])
        # Per point: its problem's constants, computed as _both_lengths computes them.
        each = np.array([[p.tx, p.tvx, p.ty, p.tvy, r, p.v_max, p.theta - 0.5 * math.pi,
                          p.theta + 0.5 * math.pi, *turn_centre(p.x, p.y, p.theta, r, 1),
                          *turn_centre(p.x, p.y, p.theta, r, -1)]
                         for p, r in ((problems[k], r) for k, r, _ in scans)])
        tx, tvx, ty, tvy, r, v, start_l, start_r, lx, ly, rx, ry = np.repeat(each, sizes,
                                                                             axis=0).T
        lengths = _lengths_at(r, tx + tvx * times, ty + tvy * times, np.array([lx, rx]),
                              np.array([ly, ry]), np.array([start_l, start_r]))
        left, right = lengths / v - times
        ends = np.cumsum(sizes)
        hits = np.flatnonzero(np.minimum(left, right) <= 0.0)
        # The first hit of each problem's stretch [end - size, end), -1 if none.
        at = np.searchsorted(hits, ends - sizes)
        for (k, r, own), end, size, a in zip(scans, ends.tolist(), sizes.tolist(),
                                             at.tolist()):
            p = problems[k]
            begin = end - size
            first = hits[a] - begin if a < len(hits) and hits[a] < end else -1
            best_t, best_turn = _root_of_scan(p.x, p.y, p.theta, r, p.v_max, p.tx, p.ty, p.tvx,
                                              p.tvy, p.tol, own, left[begin:end],
                                              right[begin:end], int(first))
            out[k] = _finish(p, r, best_t, best_turn)
    return out


def _prepare(p: Problem) -> tuple[Optional[Interception], float, float, float]:
    """Return ``(answer, r, horizon, scan step)``: the answer when no scan is needed."""
    if math.hypot(p.tx - p.x, p.ty - p.y) <= p.capture_radius:
        return Interception(Status.ALREADY_THERE, 0.0, p.tx, p.ty, 0, 0.0, 0.0), 0.0, 0.0, 0.0
    r = p.v_max / p.w_max
    horizon = p.horizon
    speed = math.hypot(p.tvx, p.tvy)
    if speed < p.v_max:
        # A slower target is reached by then whatever it does: the path to it (a full turn,
        # then straight from the circle's centre) is at most 2 pi r + r + d + speed t long.
        d = math.hypot(p.tx - p.x, p.ty - p.y)
        horizon = min(horizon, 1.01 * (2.0 * math.pi * r + r + d) / (p.v_max - speed) + 1.0)
    elif not math.isfinite(horizon):
        return Interception(Status.TOO_FAST), r, horizon, 0.0  # no bound on where to look
    # The scan step: the time the target needs to move a tenth of the turn radius; coarser
    # where that would be more than MAX_SCAN points (a target all but as fast as the
    # pursuer, with no horizon, can take aeons: its bound would fill any memory). Between
    # the jumps, sampled densely apart, g only decreases, so the first root's bracket is
    # found at any step.
    scan = max(1e-3, min(0.1 * r / max(speed, 1e-9), 0.5, horizon / 4.0), horizon / MAX_SCAN)
    return None, r, horizon, scan


def _finish(p: Problem, r: float, best_t: float, best_turn: int) -> Interception:
    """Return the interception found at ``best_t`` with ``best_turn`` (inf: none)."""
    if math.isinf(best_t):
        speed = math.hypot(p.tvx, p.tvy)
        return Interception(Status.TOO_FAST if speed >= p.v_max else Status.LEAVES_FIRST)
    px, py = p.tx + p.tvx * best_t, p.ty + p.tvy * best_t
    length, psi = path_length(p.x, p.y, p.theta, r, best_turn, px, py)
    return Interception(Status.OK, best_t, px, py, best_turn, float(psi), float(length))


def path_points(x: float, y: float, theta: float, v_max: float, w_max: float,
                sol: Interception, spacing: float = 0.05) -> list[tuple[float, float]]:
    """Return the interception path (arc, then segment) as points ``spacing`` apart."""
    if sol.status is not Status.OK:
        return [(x, y)]
    r = v_max / w_max
    cx, cy = turn_centre(x, y, theta, r, sol.turn)
    start = theta - sol.turn * 0.5 * math.pi
    n_arc = max(1, int(math.ceil(r * sol.psi / spacing)))
    pts = [(cx + r * math.cos(start + sol.turn * sol.psi * i / n_arc),
            cy + r * math.sin(start + sol.turn * sol.psi * i / n_arc)) for i in range(n_arc + 1)]
    ex, ey = pts[-1]
    seg = math.hypot(sol.x - ex, sol.y - ey)
    n_seg = max(1, int(math.ceil(seg / spacing)))
    pts += [(ex + (sol.x - ex) * i / n_seg, ey + (sol.y - ey) * i / n_seg)
            for i in range(1, n_seg + 1)]
    return pts


def optional_time(sol: Interception) -> Optional[float]:
    """Return the interception time, or None when there is none."""
    return sol.time if sol.status in (Status.OK, Status.ALREADY_THERE) else None
