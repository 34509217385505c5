"""Disc sensors: detections of targets inside the disc, Gaussian noise, clutter.

At each sampling instant a target inside sensor i's disc is detected with probability
``p_detect`` and reported at its position plus N(0, sigma^2 I); false alarms arrive as a
Poisson number with mean ``clutter_rate / rate`` per sample, uniform over the disc.
"""

from dataclasses import dataclass

import numpy as np

from mp_msgs_py.domain import Detection
from mp_msgs_py.scenario import Sensing

CLUTTER = -1
"""Truth label of a false alarm."""


@dataclass(frozen=True)
class LabelledDetection:
    """A detection and, for evaluation only, the target that caused it (or CLUTTER)."""

    detection: Detection
    truth: int


def sense(t: float, sensing: Sensing, sensor_xy: np.ndarray, radii: np.ndarray,
          target_ids: np.ndarray, target_xy: np.ndarray,
          rng: np.random.Generator) -> list[LabelledDetection]:
    """Sample every sensor once at time ``t``.

    ``sensor_xy`` (n, 2) and ``radii`` (n,) describe the discs, ``target_xy`` (m, 2) the
    targets present. The order of the draws is fixed (sensor by sensor: hits, noise,
    clutter), so a seed reproduces a run exactly.
    """
    sigma = sensing.noise_sigma
    cov = (sigma * sigma, 0.0, 0.0, sigma * sigma)
    out: list[LabelledDetection] = []
    target_xy = np.asarray(target_xy, dtype=float).reshape(-1, 2)
    sensor_xy = np.asarray(sensor_xy, dtype=float).reshape(-1, 2)
    # A sensor with no target within its radius (and a margin) in x and in y sees none.
    reach = np.asarray(radii, dtype=float)[:, None] + 1e-9
    near = np.any((np.abs(target_xy[None, :, 0] - sensor_xy[:, None, 0]) <= reach) &
                  (np.abs(target_xy[None, :, 1] - sensor_xy[:, None, 1]) <= reach), axis=1)
    for i, (centre, r) in enumerate(zip(sensor_xy, radii)):
        inside = np.flatnonzero(np.hypot(*(target_xy - centre).T) <= r) if near[i] \
            else np.empty(0, dtype=int)
        if len(inside):  # (a draw of no numbers leaves the generator as it is)
            hit = rng.random(len(inside)) < sensing.p_detect
            noise = rng.normal(0.0, sigma, size=(len(inside), 2))
            for j, n in zip(inside[hit], noise[hit]):
                x, y = target_xy[j] + n
                out.append(LabelledDetection(Detection(t, i, float(x), float(y), cov),
                                             int(target_ids[j])))
        n_false = rng.poisson(sensing.clutter_rate / sensing.rate) if sensing.clutter_rate \
            else 0
        if n_false:
            rho = r * np.sqrt(rng.random(n_false))
            phi = rng.uniform(0.0, 2.0 * np.pi, n_false)
            for rr, pp in zip(rho, phi):
                out.append(LabelledDetection(
                    Detection(t, i, float(centre[0] + rr * np.cos(pp)),
                              float(centre[1] + rr * np.sin(pp)), cov), CLUTTER))
    return out
