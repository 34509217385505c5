"""Geometry of the workspace S every node shares (plain numpy and shapely, no ROS).

Where a straight track leaves S (the simulator moves evaders with it, the tracker and the
pursuit predict with it), and a platform's free space C_free (the planner decomposes it,
the pursuit keeps its robot inside it). C-obstacles grow the obstacles by the platform's
circumscribed disc with *circumscribed* polygonal arcs (``quad_segs`` segments per quarter
circle): they contain the true C-obstacle and exceed it by at most
:func:`outer_arc_error`. The boundary of S is shrunk by rho (exact for a convex S).

GEOS (shapely's buffer) splits an arc of angle theta into ``round(theta / quantum)``
segments, quantum = pi / (2 quad_segs), not ``ceil``: a segment of a corner's arc can span up
to 1.5 quanta (measured: with the plain quantum a C-obstacle fell 0.46 % short of rho at a
61 degree corner with 8 segments, 2.3 % with 4). So the arcs are sized for a half-angle of
``3 pi / (8 quad_segs)`` (:data:`arc_half_angle`).
"""

import math
from typing import Iterable, Sequence

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

DEFAULT_QUAD_SEGS = 8


def arc_half_angle(quad_segs: int = DEFAULT_QUAD_SEGS) -> float:
    """Return the largest half-angle of one segment of a buffer's arc (see module doc)."""
    return 3.0 * math.pi / (8 * quad_segs)


def outer_radius(radius: float, quad_segs: int = DEFAULT_QUAD_SEGS) -> float:
    """Return how far from an obstacle its C-obstacle polygon reaches at most (its arcs')."""
    return radius / math.cos(arc_half_angle(quad_segs))


def outer_arc_error(radius: float, quad_segs: int = DEFAULT_QUAD_SEGS) -> float:
    """Return how far a circumscribed polygonal arc of ``radius`` strays outside the arc."""
    return outer_radius(radius, quad_segs) - radius


def c_obstacles(obstacles: Iterable[Sequence[Sequence[float]]], platform_radius: float,
                quad_segs: int = DEFAULT_QUAD_SEGS) -> list[Polygon]:
    """Return each obstacle grown by the platform disc (conservatively, see module doc)."""
    grow = outer_radius(platform_radius, quad_segs)
    return [Polygon(o).buffer(grow, quad_segs=quad_segs) for o in obstacles]


def free_space(boundary: Sequence[Sequence[float]], obstacles: Iterable[Sequence],
               platform_radius: float, quad_segs: int = DEFAULT_QUAD_SEGS) -> BaseGeometry:
    """Return C_free: S shrunk by the platform radius, minus the C-obstacles."""
    inner = Polygon(boundary).buffer(-platform_radius, join_style='mitre')
    grown = c_obstacles(obstacles, platform_radius, quad_segs)
    return inner.difference(unary_union(grown)) if grown else inner


def inside_convex(boundary: Sequence[Sequence[float]], pts: np.ndarray,
                  eps: float = 1e-9) -> np.ndarray:
    """Return which points ``pts`` (..., 2) lie in the convex CCW polygon ``boundary``.

    Closed: a point within ``eps`` metres outside an edge (its distance, not a cross
    product) counts as inside.
    """
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    rel = np.asarray(pts, dtype=float)[..., None, :] - a  # (..., edges, 2)
    cross = d[:, 0] * rel[..., 1] - d[:, 1] * rel[..., 0]
    return np.all(cross >= -eps * np.hypot(d[:, 0], d[:, 1]), axis=-1)


def perimeter_points(boundary: Sequence[Sequence[float]],
                     s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the points at arc lengths ``s`` along the boundary and their inward normals.

    ``s`` is measured counter-clockwise from the first vertex (taken modulo the perimeter);
    the normal is an angle (radians): the left normal of the edge, inward for a CCW polygon.
    This is where the paper's entry model puts a target, given a uniform ``s``.
    """
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    lengths = np.hypot(*(b - a).T)
    cum = np.cumsum(lengths)
    s = np.asarray(s, dtype=float) % cum[-1]
    i = np.minimum(np.searchsorted(cum, s, side='right'), len(a) - 1)
    along = s - (cum[i] - lengths[i])
    d = (b[i] - a[i]) / lengths[i][..., None]
    return a[i] + along[..., None] * d, np.arctan2(d[..., 0], -d[..., 1])


_HALFPLANES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
"""Each boundary's outward edge normals n and offsets n . a, by its shape and bytes."""


def _halfplanes(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    key = (a.shape, a.tobytes())
    kept = _HALFPLANES.get(key)
    if kept is None:
        if len(_HALFPLANES) > 64:  # a long run sees one or two boundaries: never grows
            _HALFPLANES.clear()
        edge = np.roll(a, -1, axis=0) - a
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for CCW order
        kept = _HALFPLANES[key] = (normal, np.einsum('ij,ij->i', normal, a))
    return kept


def exit_time(boundary: np.ndarray, x: float, y: float, vx: float, vy: float) -> float:
    """Return when a point leaving ``(x, y)`` at velocity ``(vx, vy)`` exits convex ``boundary``.

    ``boundary`` is an (n, 2) counter-clockwise convex polygon containing (x, y) (or on its
    edge). Each edge is a half-plane ``n . p <= c``; the exit is the first one crossed.
    """
    normal, offset = _halfplanes(np.asarray(boundary, dtype=float))
    rate = normal @ np.array([vx, vy])
    slack = offset - normal @ np.array([x, y])
    # Only the edges the point moves towards: no other quotient is formed (nor warns).
    times = np.divide(np.maximum(slack, 0.0), rate, out=np.full(len(rate), np.inf),
                      where=rate > 1e-15)
    return float(times.min())
