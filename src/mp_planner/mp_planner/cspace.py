"""Configuration space of a pursuer: C-obstacles, free space and C-targets (shapely).

The platform is a square that rotates, so its orientation-free, conservative footprint is
the circumscribed disc of radius rho. Growing a polygon by a disc makes circular arcs at
its convex vertices; they are approximated by polygons with ``quad_segs`` segments per
quarter circle, each arc of angle at most pi / 2 / quad_segs:

- C-obstacles are grown by rho / cos(a), a = 3 pi / (8 quad_segs) the largest half-angle of
  a segment of shapely's arcs (:func:`mp_msgs_py.workspace.arc_half_angle`), so the polygon
  *circumscribes* the true arcs: it contains the true C-obstacle and exceeds it by at most
  ``rho * (1 / cos(a) - 1)`` (safe: never too small).
- C-targets use shapely's inscribed arcs: the polygon lies inside the true C-target and
  misses at most ``r * (1 - cos(a))`` of it (safe: every configuration in it does see the
  track).

The boundary of S is shrunk by rho; for a convex S the result is exact. C-obstacles and the
free space live in :mod:`mp_msgs_py.workspace` (the pursuit needs them too) and are
re-exported here.
"""

import math
from typing import Optional, Sequence

from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

# C-obstacles and the free space are shared with the pursuit (mp_msgs_py.workspace).
from mp_msgs_py.workspace import (  # noqa: F401 (re-exported: the planner's C-space API)
    arc_half_angle,
    c_obstacles,
    DEFAULT_QUAD_SEGS,
    free_space,
    outer_arc_error,
    outer_radius,
)

PLANNING_QUAD_SEGS = 4
"""Segments per quarter circle of the C-obstacles the planner decomposes.

The cells are mostly made by the obstacles' arc vertices: with 4 instead of 8 segments the
paper map has about half the cells and a replan takes about 0.7 of the time, for a larger
conservative error (:func:`outer_arc_error`). C-targets keep the default: their inscribed
error is :func:`inner_arc_error`.
"""


def planning_free_space(boundary: Sequence[Sequence[float]], obstacles: Sequence,
                        platform_radius: float) -> BaseGeometry:
    """Return the C_free the planner decomposes (C-obstacles with PLANNING_QUAD_SEGS).

    It lies inside every controller's C_free (:func:`free_space` with the default arcs, for
    any platform up to ``platform_radius``), so that no plan leads where a pursuit's own
    check refuses to go: a coarser circumscribed arc does not contain a finer one (it is
    tangent where the finer one has a vertex), so the obstacles are grown around the finer
    arcs' vertices, :func:`outer_radius` from the corner.
    """
    return free_space(boundary, obstacles, outer_radius(platform_radius), PLANNING_QUAD_SEGS)


def inner_arc_error(radius: float, quad_segs: int = DEFAULT_QUAD_SEGS) -> float:
    """Return how far an inscribed polygonal arc of ``radius`` falls inside the arc."""
    return radius * (1.0 - math.cos(arc_half_angle(quad_segs)))


def hypothesis_region(points: Sequence[Sequence[float]], half_width: float = 0.0) -> BaseGeometry:
    """Return a track hypothesis as geometry: its polyline (or point) widened by its uncertainty.

    ``points`` are along the hypothesised rest of the track inside S; ``half_width`` > 0 makes
    it a band (the track's uncertainty) instead of a thin line.
    """
    line = LineString(points) if len(points) > 1 else LineString([points[0], points[0]])
    return line.buffer(half_width, quad_segs=DEFAULT_QUAD_SEGS) if half_width > 0 else line


def c_target(track: BaseGeometry, sensor_radius: float,
             clip: Optional[BaseGeometry] = None,
             quad_segs: int = DEFAULT_QUAD_SEGS) -> BaseGeometry:
    """Return the C-target of a track for a sensor of ``sensor_radius``.

    Configurations whose disc meets the track (inscribed arcs: see the module doc). Give
    :func:`mp_planner.decomposition.decompose` the unclipped region: it clips it to the free
    space exactly, where an overlay here would copy the obstacles' boundaries (to rounding)
    into it. ``clip`` (for example S or C_free) is for display and areas.
    """
    grown = track.buffer(sensor_radius, quad_segs=quad_segs)
    return grown if clip is None else grown.intersection(clip)


def hypothesis_c_target(points: Sequence[Sequence[float]], half_width: float,
                        sensor_radius: float, quad_segs: int = DEFAULT_QUAD_SEGS) -> BaseGeometry:
    """Return the C-target of a hypothesis band: its polyline grown by half_width + radius.

    The band is the polyline grown by ``half_width`` and its C-target the band grown by the
    radius; growing by two discs is growing by one of the summed radius (Minkowski sums), so
    one buffer gives the same region with half the arc vertices, inscribed within
    ``(half_width + r) (1 - cos(pi / 4q))``. Fewer vertices, fewer cells.
    """
    line = LineString(points) if len(points) > 1 else LineString([points[0], points[0]])
    return line.buffer(max(half_width, 0.0) + sensor_radius, quad_segs=quad_segs)


def polygons(geom: BaseGeometry) -> list[Polygon]:
    """Return the polygons of a (multi)polygon or collection, dropping lower dimensions."""
    if isinstance(geom, Polygon):
        return [geom] if not geom.is_empty else []
    if isinstance(geom, MultiPolygon):
        return [g for g in geom.geoms if not g.is_empty]
    return [g for part in getattr(geom, 'geoms', []) for g in polygons(part)]
