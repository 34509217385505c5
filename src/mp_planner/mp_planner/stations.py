"""Where the pursuers that do not pursue wait: stations of maximum track coverage.

The catch strategy's detection mode (the paper's own rule, "the other pursuers stay in
detection mode and are re-placed to maximise the coverage of the targets not yet seen"):
whenever the team changes, each free pursuer in turn takes the candidate point of C_free
where its sensor adds the most P_S^k to the others' (those pursuing count for nothing: they
are leaving), less what driving there costs. Candidates are a grid over C_free, not only the
cells' centroids: an obstacle-free map is one cell. A pursuer keeps its station unless a new
one is clearly better, so the team settles instead of wandering.
"""

from dataclasses import dataclass
import math
from typing import Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from mp_planner.coverage import gains_from_intervals, heading_intervals, perimeter_rule
from mp_pursuit.detour import DetourPlanner

GRID = 0.5
"""Spacing (m) of the candidate stations."""
PANELS_PER_METRE = 2.0
"""Quadrature of the coverage gains (as the placement polish's)."""
KEEP = 0.002
"""P_S^k by which a new station must beat the current one (hysteresis)."""


@dataclass(frozen=True)
class Station:
    """A pursuer's station and the route to it."""

    goal: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    gain: float
    """The coverage it adds there, over the others."""


class Stations:
    """Chooses and remembers the free pursuers' stations for one map."""

    def __init__(self, boundary: Sequence[Sequence[float]], free: BaseGeometry):
        self._boundary = np.asarray(boundary, dtype=float)
        self._free = free
        # Prepared once, in place: shapely's functions then use it, without a LineString
        # object or the prepared wrapper (some 20 us a test).
        shapely.prepare(free)
        x0, y0, x1, y1 = free.bounds
        grid = [(x, y) for x in np.arange(x0 + GRID / 2, x1, GRID)
                for y in np.arange(y0 + GRID / 2, y1, GRID)]
        self.candidates = np.array([p for p in grid if shapely.contains(free, Point(p))],
                                   dtype=float).reshape(-1, 2)
        self._routes = DetourPlanner(free)
        self._rule = perimeter_rule(self._boundary, PANELS_PER_METRE)
        self._intervals: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # by radius
        self.current: dict[int, Station] = {}

    def _gains(self, centres: np.ndarray, radii: np.ndarray, k: int, me: int,
               candidates: np.ndarray | None = None) -> np.ndarray:
        """Return P_S^k with sensor ``me`` at each candidate, minus P_S^k now."""
        lo, hi = heading_intervals(self._boundary, self._rule, centres, radii)
        r = float(radii[me])
        if candidates is not None:
            c_lo, c_hi = heading_intervals(self._boundary, self._rule, candidates,
                                           np.full(len(candidates), r))
        else:
            # The candidates' intervals depend on the radius only: computed once per map.
            if r not in self._intervals:
                self._intervals[r] = heading_intervals(
                    self._boundary, self._rule, self.candidates, np.full(len(self.candidates), r))
            c_lo, c_hi = self._intervals[r]
        return gains_from_intervals(self._rule, lo, hi, k, me, c_lo, c_hi)

    def choose(self, positions: Mapping[int, tuple[float, float]], radii: Mapping[int, float],
               free: Sequence[int], k: int, weight: float,
               cost_per_metre: float) -> dict[int, Station]:
        """Return the station of every pursuer of ``free`` (``positions``: every pursuer's).

        Pursuers not in ``free`` pursue: they do not count. Each free pursuer in turn, the
        others at their stations (or where they are), takes the candidate maximising
        ``weight * gain - cost_per_metre * distance``; it stays put when nothing pays.
        """
        self.current = {i: s for i, s in self.current.items() if i in free}
        order = sorted(free)
        if len(order) < k or not len(self.candidates):
            return {}
        out = {}
        for i in order:
            team = list(order)
            centres = np.array([self._at(j, positions) for j in team])
            r = np.array([radii[j] for j in team])
            me = team.index(i)
            gains = self._gains(centres, r, k, me)
            here = np.asarray(positions[i], dtype=float)
            reward = weight * gains - cost_per_metre * np.hypot(*(self.candidates - here).T)
            best = int(np.argmax(reward))
            old = self.current.get(i)
            if old is not None:
                kept = self._gains(centres, r, k, me, np.array([old.goal]))[0]
                if gains[best] < kept + KEEP:
                    out[i] = self._route(i, positions[i], old.goal, kept)
                    continue
            if reward[best] <= 0.0 or gains[best] <= KEEP:
                out[i] = Station(tuple(map(float, here)), (), 0.0)
            else:
                goal = tuple(map(float, self.candidates[best]))
                out[i] = self._route(i, positions[i], goal, float(gains[best]))
            self.current[i] = out[i]
        return out

    def _at(self, j: int, positions: Mapping[int, tuple[float, float]]) -> tuple[float, float]:
        s = self.current.get(j)
        return s.goal if s is not None else tuple(positions[j])

    def _route(self, i: int, start: Sequence[float], goal: tuple[float, float],
               gain: float) -> Station:
        if math.hypot(goal[0] - start[0], goal[1] - start[1]) < 1e-6:
            return Station(goal, (), gain)
        if shapely.covers(self._free, shapely.linestrings([tuple(start), goal])):
            return Station(goal, (goal,), gain)
        route = self._routes.route(start, goal)
        return Station(goal, tuple(route) if route else (), gain)
