"""Detection as motion: the pursuers that do not pursue sweep strips of S back and forth.

A parked disc only sees the lines through it (P_S^1 of the best placement of the paper's five
discs is about 0.7 of the entry model's lines); a moving disc sweeps ``2 r v`` square metres
per second, and a target stays in S for tens of seconds, so sweeping meets far more of them.
The free pursuers split the bounding box of C_free into as many vertical strips, in the
order of their x (so nobody crosses another's strip), and each drives its strip's centre
line from end to end and back, around obstacles on the free space's visibility graph. When
the team changes (a pursuer leaves to pursue, or comes back) the strips are cut anew.
"""

from dataclasses import dataclass
import math
from typing import Mapping, Sequence

import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from mp_pursuit.detour import DetourPlanner

REACHED = 0.3
"""Distance (m) at which a patrol leg's end counts as reached (then the leg turns back)."""


@dataclass(frozen=True)
class Leg:
    """A pursuer's current patrol leg: its strip and the end it drives to."""

    strip: tuple[float, float]
    """The strip's x range."""
    ends: tuple[tuple[float, float], tuple[float, float]]
    """The centre line's two ends in C_free (bottom, top)."""
    to: int
    """Which end it drives to now (0 or 1)."""


class Patrol:
    """Keeps the free pursuers' strips and legs for one map."""

    def __init__(self, free: BaseGeometry, margin: float = 0.3):
        self._free = free
        # Prepared once, in place: shapely's functions then use it, without a LineString
        # object or the prepared wrapper (some 20 us a test).
        shapely.prepare(free)
        self._routes = DetourPlanner(free)
        x0, y0, x1, y1 = free.bounds
        self._box = (x0, y0, x1, y1)
        self._margin = margin
        self.legs: dict[int, Leg] = {}
        self._team: tuple[int, ...] = ()

    def plans(self, positions: Mapping[int, tuple[float, float]],
              free: Sequence[int]) -> dict[int, list[tuple[float, float]]]:
        """Return every free pursuer's waypoints now (its route to its leg's end)."""
        team = tuple(sorted(free, key=lambda i: (positions[i][0], i)))
        if set(team) != set(self._team):
            self._cut(team, positions)
        out = {}
        for i in team:
            leg = self.legs[i]
            here = positions[i]
            goal = leg.ends[leg.to]
            if math.hypot(goal[0] - here[0], goal[1] - here[1]) <= REACHED:
                leg = Leg(leg.strip, leg.ends, 1 - leg.to)
                self.legs[i] = leg
                goal = leg.ends[leg.to]
            out[i] = self._route(here, goal)
        return out

    def _cut(self, team: tuple[int, ...], positions: Mapping[int, tuple[float, float]]) -> None:
        x0, y0, x1, y1 = self._box
        width = (x1 - x0) / max(len(team), 1)
        self._team = team
        old = self.legs
        self.legs = {}
        for n, i in enumerate(team):
            lo, hi = x0 + n * width, x0 + (n + 1) * width
            x = 0.5 * (lo + hi)
            ends = (self._free_point(x, y0 + self._margin), self._free_point(x, y1 - self._margin))
            # Keep going the way it went; a new patroller heads for the nearer end first.
            if i in old:
                to = old[i].to
            else:
                here = positions[i]
                to = int(math.dist(here, ends[1]) < math.dist(here, ends[0]))
            self.legs[i] = Leg((lo, hi), ends, to)

    def _free_point(self, x: float, y: float) -> tuple[float, float]:
        p = Point(x, y)
        if shapely.contains(self._free, p):
            return (x, y)
        q = nearest_points(self._free.buffer(-1e-6), p)[0]
        return (q.x, q.y)

    def _route(self, start: Sequence[float], goal: tuple[float, float]
               ) -> list[tuple[float, float]]:
        if shapely.covers(self._free, shapely.linestrings([tuple(start), goal])):
            return [goal]
        route = self._routes.route(start, goal)
        return list(route) if route else [goal]


def strip_of(x: float, legs: Mapping[int, Leg]) -> int:
    """Return the pursuer whose strip holds ``x`` (tests and figures)."""
    return next(i for i, leg in legs.items() if leg.strip[0] <= x <= leg.strip[1])

