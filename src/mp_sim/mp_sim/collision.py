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


def pursuer_hits(xy: np.ndarray, radii: np.ndarray, index: int) -> Optional[int]:
    """Return the first other pursuer whose platform disc overlaps ``index``'s, or None."""
    d = np.hypot(*(xy - xy[index]).T)
    overlap = d < radii + radii[index]
    overlap[index] = False
    hits = np.flatnonzero(overlap)
    return int(hits[0]) if len(hits) else None
