"""Platform collisions: a pursuer's circumscribed disc against obstacles, S and the others."""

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
