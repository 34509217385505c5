"""Platform collisions: a pursuer's circumscribed disc against obstacles, S and the others.

Most steps no platform is near anything: :meth:`CollisionChecker.static_hits` first keeps
the discs that are certainly clear (inside every edge's half-plane of S and beyond every
obstacle's box, by more than the radius and a margin far above the rounding of either
side), and asks GEOS only about the others, so its answers are GEOS's.
"""

from typing import Optional, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon


class CollisionChecker:
    """Tests platform discs against the static world (obstacles, boundary of S)."""

    def __init__(self, boundary: Sequence[Sequence[float]],
                 obstacles: Sequence[Sequence[Sequence[float]]]):
        self._boundary = shapely.LinearRing(boundary)
        self._region = Polygon(boundary)
        self._obstacles = [Polygon(o) for o in obstacles]
        for geom in [self._boundary, self._region, *self._obstacles]:
            shapely.prepare(geom)
        # S's edges as half-planes n . p >= c, unit inward normals (S counter-clockwise): a
        # point beyond r of every edge's line lies inside S (in its kernel) and further
        # than r from its edges.
        a = np.asarray(boundary, dtype=float).reshape(-1, 2)
        edge = np.roll(a, -1, axis=0) - a
        length = np.hypot(edge[:, 0], edge[:, 1])
        self._halfplanes = None
        if self._region.exterior.is_ccw and np.all(length > 0.0):
            normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / length[:, None]
            self._halfplanes = normal, np.einsum('ij,ij->i', normal, a)
        self._boxes = np.array([o.bounds for o in self._obstacles], dtype=float).reshape(-1, 4)

    def static_hit(self, x: float, y: float, radius: float) -> Optional[str]:
        """Return what a disc at (x, y) touches (``'boundary'``, ``'obstacle_<j>'``) or None."""
        p = shapely.Point(x, y)
        if not self._region.contains(p) or self._boundary.distance(p) < radius:
            return 'boundary'
        for j, obs in enumerate(self._obstacles):
            if obs.distance(p) < radius:
                return f'obstacle_{j}'
        return None

    def static_hits(self, x: np.ndarray, y: np.ndarray, radii: np.ndarray
                    ) -> list[Optional[str]]:
        """Return :meth:`static_hit` of every disc (GEOS's same predicates, in one call each)."""
        x, y, radii = (np.asarray(v, dtype=float) for v in (x, y, radii))
        out: list[Optional[str]] = [None] * len(x)
        ask = np.flatnonzero(~self._clear(x, y, radii))
        if len(ask):
            for i, hit in zip(ask.tolist(), self._geos_hits(x[ask], y[ask], radii[ask])):
                out[i] = hit
        return out

    _MARGIN = 1e-9
    """m; far above the rounding of GEOS's distances and of the tests in :meth:`_clear`."""

    def _clear(self, x: np.ndarray, y: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Return which discs certainly touch nothing static (False: not certain)."""
        if self._halfplanes is None:
            return np.zeros(len(x), dtype=bool)
        reach = (radii + self._MARGIN)[:, None]
        normal, offset = self._halfplanes
        x, y = x[:, None], y[:, None]
        inside = np.all(normal[:, 0] * x + normal[:, 1] * y - offset > reach, axis=1)
        # Beyond an obstacle's box by more than the reach in x or in y: beyond the obstacle.
        x0, y0, x1, y1 = self._boxes.T
        beyond = (x < x0 - reach) | (x > x1 + reach) | (y < y0 - reach) | (y > y1 + reach)
        return inside & np.all(beyond, axis=1)

    def _geos_hits(self, x: np.ndarray, y: np.ndarray, radii: np.ndarray
                   ) -> list[Optional[str]]:
        p = shapely.points(x, y)
        off = ~shapely.contains(self._region, p) | (shapely.distance(self._boundary, p) < radii)
        near = np.array([shapely.distance(obs, p) for obs in self._obstacles]
                        ).reshape(-1, len(p)) < radii
        out: list[Optional[str]] = []
        for i in range(len(p)):
            if off[i]:
                out.append('boundary')
            else:
                hit = np.flatnonzero(near[:, i])
                out.append(f'obstacle_{hit[0]}' if len(hit) else None)
        return out


def overlaps(xy: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Return, for every pair of pursuers, whether their platform discs overlap (n, n).

    Row i is what :func:`pursuer_hits` computes for pursuer i (the same operations).
    """
    d = np.hypot(*(xy[None, :, :] - xy[:, None, :]).transpose(2, 0, 1))
    out = d < radii[None, :] + radii[:, None]
    np.fill_diagonal(out, False)
    return out


def pursuer_hits(xy: np.ndarray, radii: np.ndarray, index: int) -> Optional[int]:
    """Return the first other pursuer whose platform disc overlaps ``index``'s, or None."""
    d = np.hypot(*(xy - xy[index]).T)
    overlap = d < radii + radii[index]
    overlap[index] = False
    hits = np.flatnonzero(overlap)
    return int(hits[0]) if len(hits) else None
