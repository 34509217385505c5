"""The hypothesis band of a track: the rest of its line inside S, widened by its uncertainty.

The one definition both the tracker (its markers) and the planner (its C-targets) use, from
the estimate the tracker publishes (:class:`~mp_msgs_py.domain.TrackEstimate`: position at
its stamp, velocity, their covariances). ROS-free.

The band starts at the predicted position at time ``t`` and runs along the estimated
velocity to where the line leaves S. Its half-width is ``sigmas`` standard deviations of
the predicted position *across* the line at the band's far end (where it is largest), with
a floor. The estimate carries no cross-covariance between position and velocity (Odometry
has none), and the tracker's is not zero: its fit is uncorrelated at the mean detection
time t_c, so at a later stamp ``cov(p, v) = var_v (stamp - t_c)``. Instead of neglecting it
(which would make the band too thin), the band uses the Cauchy-Schwarz bound
``std(p + v h) <= std(p) + std(v) |h|``: never thinner than the truth, exact when the
position error at the stamp is all from the velocity (far from t_c, the usual case between
events), at most sqrt(2) too wide for a stamp after t_c (in the default scenario's run 20-25 %
wider than the band that neglects the cross term). Neglected: the uncertainty
*along* the line (where on it the target is: the band runs to the boundary anyway, and its
start is as uncertain along the line as across it at that time).
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from mp_msgs_py.domain import TrackEstimate
from mp_msgs_py.workspace import exit_time

SIGMAS = 2.0
"""Half-width of a band in standard deviations of the predicted position."""
MIN_HALF_WIDTH = 0.05
"""Floor of a band's half-width (m): a many-times-observed line is still a target's width."""
ON_EDGE = 1e-9
"""Tolerance of the inside test (a cross product, m^2): a point on S's edge is inside."""

Edges = tuple[tuple[float, float, float, float], ...]
"""S's edges as ``(a_x, a_y, d_x, d_y)``, ``d = b - a``: the inside test's terms."""


def boundary_edges(boundary: Sequence[Sequence[float]]) -> Edges:
    """Return the edges of S (convex, counter-clockwise) for :func:`inside`."""
    a = np.asarray(boundary, dtype=float).reshape(-1, 2)
    d = np.roll(a, -1, axis=0) - a
    return tuple(zip(*a.T.tolist(), *d.T.tolist()))


def inside(edges: Edges, x: float, y: float) -> bool:
    """Return whether ``(x, y)`` is in S (on its edge counts as in): time_in_s's test.

    The same cross products as :func:`time_in_s`'s arrays, float for float, for a caller
    that keeps S's edges (the deleter: no arrays a track and update).
    """
    return all(dx * (y - ay) - dy * (x - ax) >= -ON_EDGE for ax, ay, dx, dy in edges)


@dataclass(frozen=True)
class TrackHypothesis:
    """A hypothesised track: the rest of its line inside S as a polyline, and a half-width.

    ``points`` is the polyline (the position at the band's time, then the exit from S);
    ``half_width`` (m) is how far either side of it the target may be.
    """

    track_id: int
    points: tuple[tuple[float, float], ...]
    half_width: float


def time_in_s(boundary: Sequence[Sequence[float]], x: float, y: float, vx: float,
              vy: float) -> Optional[float]:
    """Return how long a point leaving ``(x, y)`` at ``(vx, vy)`` stays in S, or None.

    None when the point is not in S (on its edge counts as in); ``inf`` when it never
    leaves (no velocity). ``boundary`` is S, convex and counter-clockwise.
    """
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    cross = d[:, 0] * (y - a[:, 1]) - d[:, 1] * (x - a[:, 0])
    if not np.all(cross >= -ON_EDGE):
        return None
    return exit_time(a, x, y, vx, vy)


def hypothesis_band(estimate: TrackEstimate, boundary: Sequence[Sequence[float]],
                    t: Optional[float] = None, sigmas: float = SIGMAS,
                    floor: float = MIN_HALF_WIDTH) -> Optional[TrackHypothesis]:
    """Return the band of ``estimate``'s line from time ``t`` on (see the module doc).

    ``t`` defaults to the estimate's stamp; another time moves the start along the line and
    widens the band by the velocity's uncertainty over the longer horizon (so an older
    estimate never gives a thinner band). None once the position at ``t`` is not in S or
    the line does not leave S (no velocity).
    """
    t = estimate.stamp if t is None else t
    x, y = estimate.at(t)
    vx, vy = estimate.vx, estimate.vy
    leave = time_in_s(boundary, x, y, vx, vy)
    if leave is None or not math.isfinite(leave) or leave <= 0.0:
        return None
    speed = math.hypot(vx, vy)
    nx, ny = -vy / speed, vx / speed  # across the line
    var_p = _along(estimate.position_cov, nx, ny)
    var_v = _along(estimate.velocity_cov, nx, ny)
    # The bound grows with |h|, so over the band it is largest at one of its ends.
    horizon = max(abs(t - estimate.stamp), abs(t + leave - estimate.stamp))
    std = math.sqrt(var_p) + math.sqrt(var_v) * horizon
    far = (x + vx * leave, y + vy * leave)
    return TrackHypothesis(estimate.track_id, ((x, y), far), max(sigmas * std, floor))


def _along(cov: Sequence[float], nx: float, ny: float) -> float:
    """Return the variance along the unit vector n of a row-major 2x2 covariance."""
    xx, xy, yx, yy = cov
    return max(xx * nx * nx + (xy + yx) * nx * ny + yy * ny * ny, 0.0)
