"""Clairvoyant bounds on the captures of a scenario, from the targets' true lines.

Both bounds know each target's line from the instant it enters S (no detection, no
tracking) and move the pursuers on the interception solver's model (turn on the minimum
circle at v_max, then straight: :func:`mp_pursuit.intercept.solve`). A *leg* is one
pursuer going after one target: it leaves, at ``max(free, entry)``, from where it was left;
it *reaches* the target at the first time its path can be at the target's position, and
the target counts as captured when that time is before the target leaves S (the issue's
definition; the capture timeframe is then spent with the target, and the pursuer is free
again ``capture_timeframe`` later, where it met it, heading as the target).

Obstacles: when the turn-then-straight path leaves C_free, the leg's time is the first t at
which ``max(turn-then-straight length, shortest route in C_free)`` (the detour planner's
visibility-graph route, :class:`mp_pursuit.detour.DetourPlanner`) fits in ``v_max t``, and
the meeting point is in C_free or within the capture threshold of it. Both lengths are lower
bounds of a feasible path's, so obstacles never make a leg look slower than it can be.

- :func:`entry_bound`: a target counts when *some* pursuer, leaving its initial pose when
  the target enters, reaches it (a pursuer may count for several targets at once, but
  always from its initial pose).
- :func:`assignment_bound`: each pursuer takes a *sequence* of targets, one at a time, each
  leg from where the last capture left it; the sequences (which pursuer takes which targets
  in which order) maximise the number captured. Exact search: per pursuer, a label-setting
  over (targets taken, last target) keeping the earliest finish (a pursuer that finishes
  earlier can ride along the last target's line, which is slower than the pursuer, so the
  earlier label dominates, up to the heading), then a set-packing over the pursuers of the
  disjoint target sets they can take.

Neither bound contains the other: the entry bound shares pursuers between targets, the
assignment bound moves them (a pursuer left in the middle of S by one capture may reach a
target that none reaches from the initial poses). Both leave a pursuer where it is until
it has a target: a strategy that positions idle pursuers better could beat them.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from shapely.geometry import LineString, Point
from shapely.ops import nearest_points
from shapely.prepared import prep

from mp_msgs_py.scenario import PursuerSpec, Scenario
from mp_msgs_py.workspace import free_space
from mp_pursuit.detour import DetourPlanner
from mp_pursuit.intercept import path_length, path_points, solve, Status
from mp_sim.evaders import Evader, scenario_evaders

SCAN_STEP = 1.0
"""s; the blocked legs' scan for the first feasible time, then bisection to ``TOL``."""
TOL = 1e-3
MAX_TARGETS = 14
"""The exact assignment search is exponential in the targets of a scenario."""


def target_lines(scenario: Scenario) -> list[Evader]:
    """Return every target's true line (the simulator's evaders), by id."""
    return scenario_evaders(scenario)


@dataclass(frozen=True)
class Leg:
    """One pursuer reaching one target."""

    pursuer: int
    target: int
    start: float
    meet: float
    x: float
    y: float
    """Where the pursuer met the target."""


@dataclass(frozen=True)
class Bound:
    """The targets a bound captures, with the legs that capture them."""

    legs: tuple[Leg, ...]

    @property
    def captured(self) -> dict[int, float]:
        """Target -> the time it is reached."""
        return {leg.target: leg.meet for leg in self.legs}


class LegSolver:
    """Leg times of one scenario's pursuers on its map (module doc)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        rho = max(p.platform_radius for p in scenario.pursuers)
        self._free = free_space(scenario.boundary, scenario.obstacles, rho)
        self._free_prep = prep(self._free)
        self._detours: Optional[DetourPlanner] = None  # built on the first blocked leg
        self.threshold = scenario.capture_threshold

    def meet(self, spec: PursuerSpec, x: float, y: float, theta: float, start: float,
             line: Evader) -> Optional[tuple[float, float, float]]:
        """Return ``(time, x, y)``: where the pursuer first reaches ``line``'s target.

        It leaves ``(x, y, theta)`` at ``start`` (or the target's entry, if later); None when
        it cannot reach it before the target leaves S.
        """
        start = max(start, line.t_enter)
        horizon = line.t_exit - start
        if horizon < 0.0:
            return None
        tx, ty = line.at(start)
        sol = solve(x, y, theta, spec.v_max, spec.w_max, tx, ty, line.vx, line.vy, horizon)
        if sol.status is Status.ALREADY_THERE:
            return start, tx, ty
        if sol.status is not Status.OK:
            return None
        path = path_points(x, y, theta, spec.v_max, spec.w_max, sol)
        if self._free_prep.covers(LineString(path)):
            return start + sol.time, sol.x, sol.y
        return self._blocked(spec, x, y, theta, start, line, sol.time, horizon)

    def _reach(self, spec: PursuerSpec, x: float, y: float, theta: float, start: float,
               line: Evader, t: float) -> Optional[tuple[float, float]]:
        """Return the meeting point if the pursuer can be at the target at ``start + t``."""
        gx, gy = line.at(start + t)
        goal = Point(gx, gy)
        if not self._free_prep.covers(goal):
            near = nearest_points(self._free, goal)[0]
            if near.distance(goal) > self.threshold:
                return None  # over an obstacle, out of reach
            gx, gy = near.x, near.y
        r = spec.v_max / spec.w_max
        turn = min(float(path_length(x, y, theta, r, side, np.array([gx]), np.array([gy]))[0][0])
                   for side in (1, -1))
        if turn > spec.v_max * t:
            return None
        if self._detours is None:
            self._detours = DetourPlanner(self._free)
        route = self._detours.route((x, y), (gx, gy))
        if route is None:
            return None
        pts = np.array([(x, y), *route])
        if float(np.hypot(*np.diff(pts, axis=0).T).sum()) > spec.v_max * t:
            return None
        return gx, gy

    def _blocked(self, spec: PursuerSpec, x: float, y: float, theta: float, start: float,
                 line: Evader, t0: float, horizon: float) -> Optional[tuple[float, float, float]]:
        """Scan from the unobstructed time for the first feasible one, then bisect."""
        lo = None
        for t in [*np.arange(t0, horizon, SCAN_STEP), horizon]:
            hit = self._reach(spec, x, y, theta, start, line, float(t))
            if hit is None:
                lo = float(t)
                continue
            hi = float(t)
            while lo is not None and hi - lo > TOL:
                mid = 0.5 * (lo + hi)
                if (found := self._reach(spec, x, y, theta, start, line, mid)) is None:
                    lo = mid
                else:
                    hi, hit = mid, found
            return start + hi, hit[0], hit[1]
        return None

def entry_bound(scenario: Scenario, solver: Optional[LegSolver] = None) -> Bound:
    """Return the any-pursuer-at-entry bound (module doc): each target's first reacher."""
    solver = solver or LegSolver(scenario)
    legs = []
    for line in target_lines(scenario):
        best = None
        for i, p in enumerate(scenario.pursuers):
            m = solver.meet(p, p.x, p.y, p.theta, line.t_enter, line)
            if m is not None and (best is None or m[0] < best.meet):
                best = Leg(i, line.target_id, line.t_enter, *m)
        if best is not None:
            legs.append(best)
    return Bound(tuple(legs))


@dataclass(frozen=True)
class _Label:
    finish: float
    x: float
    y: float
    theta: float
    legs: tuple[Leg, ...]


def pursuer_sequences(scenario: Scenario, index: int, lines: Sequence[Evader],
                      solver: LegSolver) -> dict[int, tuple[Leg, ...]]:
    """Return the target sets pursuer ``index`` can capture one after another.

    Keys are bit masks over ``lines``; each value is the legs of the sequence of that set
    that finishes first.
    """
    p = scenario.pursuers[index]
    dwell = scenario.capture_timeframe
    labels: dict[tuple[int, int], _Label] = {(0, -1): _Label(0.0, p.x, p.y, p.theta, ())}
    frontier = [(0, -1)]
    while frontier:
        grown = []
        for key in frontier:
            mask, _ = key
            lab = labels[key]
            for k, line in enumerate(lines):
                if mask >> k & 1 or line.t_exit <= max(lab.finish, line.t_enter):
                    continue
                m = solver.meet(p, lab.x, lab.y, lab.theta, lab.finish, line)
                if m is None:
                    continue
                leg = Leg(index, line.target_id, max(lab.finish, line.t_enter), *m)
                new = (mask | 1 << k, k)
                finish = m[0] + dwell
                if new not in labels or finish < labels[new].finish:
                    if new not in labels:
                        grown.append(new)
                    labels[new] = _Label(finish, m[1], m[2], line.heading, lab.legs + (leg,))
        frontier = grown
    best: dict[int, tuple[Leg, ...]] = {}
    for (mask, _), lab in labels.items():
        if mask not in best or lab.finish < _finish(best[mask], dwell):
            best[mask] = lab.legs
    return best


def _finish(legs: tuple[Leg, ...], dwell: float) -> float:
    return legs[-1].meet + dwell if legs else 0.0


def assignment_bound(scenario: Scenario, solver: Optional[LegSolver] = None) -> Bound:
    """Return the clairvoyant assignment bound (module doc).

    The most targets captured by disjoint sequences, one per pursuer.
    """
    solver = solver or LegSolver(scenario)
    lines = target_lines(scenario)
    if len(lines) > MAX_TARGETS:
        raise ValueError(f'{scenario.name}: {len(lines)} targets, the exact search takes at '
                         f'most {MAX_TARGETS}')
    # Set packing over the pursuers: reachable unions of disjoint sets, with who took what.
    unions: dict[int, tuple[Leg, ...]] = {0: ()}
    for i in range(len(scenario.pursuers)):
        options = pursuer_sequences(scenario, i, lines, solver)
        grown = dict(unions)
        for u, legs in unions.items():
            for mask, own in options.items():
                if mask and not mask & u and (u | mask) not in grown:
                    grown[u | mask] = legs + own
        unions = grown
    best = max(unions, key=lambda u: (bin(u).count('1'), -u))
    return Bound(tuple(sorted(unions[best], key=lambda leg: leg.target)))

