"""Unicycle kinematics, integrated exactly (the sim's motion, the controllers' prediction).

With constant inputs (v, w) over a step the unicycle moves on a circular arc, so the step
is the closed form, not an Euler approximation. Written as
``dx = v dt cos(th + w dt / 2) sinc(w dt / 2)`` (and likewise for y), it is exact for every
w, including w = 0, with no division by a small w.
"""

import numpy as np

from mp_msgs_py.domain import wrap_angle


def saturate(v: np.ndarray, w: np.ndarray, v_max: np.ndarray,
             w_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip each input to its bound: |v| <= v_max, |w| <= w_max (elementwise)."""
    if type(v) is np.ndarray and type(w) is np.ndarray:
        # The sim's arrays: the method is what np.clip calls for an array (the same loop,
        # the same values), without np.clip's dispatch (half its 3 us a call).
        return v.clip(-v_max, v_max), w.clip(-w_max, w_max)
    return np.clip(v, -v_max, v_max), np.clip(w, -w_max, w_max)


def integrate_unicycle(x: np.ndarray, y: np.ndarray, theta: np.ndarray, v: np.ndarray,
                       w: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance unicycles by ``dt`` seconds under constant inputs (arrays broadcast)."""
    half = 0.5 * np.asarray(w) * dt
    # np.sinc(u) = sin(pi u) / (pi u), so sinc(half / pi) = sin(half) / half.
    chord = np.asarray(v) * dt * np.sinc(half / np.pi)
    mid = np.asarray(theta) + half
    return x + chord * np.cos(mid), y + chord * np.sin(mid), wrap_angle(theta + 2.0 * half)
