"""Geometry of the workspace S every node shares: where a straight track leaves it.

(Plain numpy, no ROS: the simulator moves evaders with it, the tracker and the pursuit
predict with it.)
"""

import numpy as np


def exit_time(boundary: np.ndarray, x: float, y: float, vx: float, vy: float) -> float:
    """Return when a point leaving ``(x, y)`` at velocity ``(vx, vy)`` exits convex ``boundary``.

    ``boundary`` is an (n, 2) counter-clockwise convex polygon containing (x, y) (or on its
    edge). Each edge is a half-plane ``n . p <= c``; the exit is the first one crossed.
    """
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    edge = b - a
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for CCW order
    rate = normal @ np.array([vx, vy])
    slack = np.einsum('ij,ij->i', normal, a) - normal @ np.array([x, y])
    with np.errstate(divide='ignore', over='ignore'):
        times = np.where(rate > 1e-15, np.maximum(slack, 0.0) / np.where(rate > 0, rate, 1.0),
                         np.inf)
    return float(times.min())
