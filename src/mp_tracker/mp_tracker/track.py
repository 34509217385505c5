"""One track: its detections, the straight-line fit, its detection events and hypothesis.

The line is a maximum a posteriori fit of ``p(t) = p_c + v (t - t_c)`` (t_c the mean
detection time, so position and velocity errors are uncorrelated) with isotropic
measurement noise sigma^2 and a prior ``v ~ N(0, sigma_v^2 I)`` from the speed limit: one
detection gives a track whose predicted uncertainty grows as the limit allows, many give a
tight line. Events are recomputed from each sensor's sorted detection times, so
out-of-order detections count right; an event needs ``min_detections`` samples.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

from mp_msgs_py.domain import Detection, TrackEstimate
from mp_msgs_py.workspace import exit_time


@dataclass(frozen=True)
class TrackModel:
    """Parameters shared by all tracks."""

    sigma: float
    """Measurement noise (m), if a detection gives none."""
    v_max: float
    """Speed limit of targets (m/s)."""
    event_gap: float
    """A sensor's detections further apart than this (s) are separate events."""
    min_detections: int
    """Detections an event needs to count (clutter rarely lines up that often)."""

    @property
    def sigma_v(self) -> float:
        """Prior std of each velocity component: speed uniform in [0, v_max]."""
        return self.v_max / math.sqrt(3.0)


@dataclass
class Track:
    """A hypothesis: the detections assigned to one target."""

    track_id: int
    model: TrackModel
    detections: list[Detection] = field(default_factory=list)
    _keys: set = field(default_factory=set)

    def add(self, det: Detection) -> bool:
        """Add a detection; a duplicate (same sensor, time, place) is ignored."""
        key = (det.sensor, round(det.stamp, 9), det.x, det.y)
        if key in self._keys:
            return False
        self._keys.add(key)
        self.detections.append(det)
        return True

    @property
    def last_time(self) -> float:
        """Time of the newest detection."""
        return max(d.stamp for d in self.detections)

    def fit(self) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        """Return ``(p_c, v, t_c, var_p, var_v)``: the MAP line and its variances."""
        t = np.array([d.stamp for d in self.detections])
        xy = np.array([(d.x, d.y) for d in self.detections])
        var = np.array([max(d.covariance[0], 1e-12) if d.covariance[0] > 0 else
                        self.model.sigma ** 2 for d in self.detections])
        w = 1.0 / var
        tc = float(w @ t / w.sum())
        pc = (w @ xy) / w.sum()
        dt = t - tc
        info_v = float(w @ (dt * dt)) + 1.0 / self.model.sigma_v ** 2
        v = (w * dt) @ (xy - pc) / info_v
        return pc, v, tc, 1.0 / w.sum(), 1.0 / info_v

    def predict(self, t: float) -> tuple[np.ndarray, float]:
        """Return the predicted position at ``t`` and its variance (per axis)."""
        pc, v, tc, var_p, var_v = self.fit()
        return pc + v * (t - tc), var_p + var_v * (t - tc) ** 2

    def events(self) -> list[tuple[int, float, float, int]]:
        """Return the detection events ``(sensor, start, end, detections)``, by start time."""
        out = []
        by_sensor: dict[int, list[float]] = {}
        for d in self.detections:
            by_sensor.setdefault(d.sensor, []).append(d.stamp)
        for sensor, times in by_sensor.items():
            times.sort()
            start = prev = times[0]
            count = 1
            for t in times[1:]:
                if t - prev > self.model.event_gap:
                    out.append((sensor, start, prev, count))
                    start, count = t, 0
                prev = t
                count += 1
            out.append((sensor, start, prev, count))
        return sorted(out, key=lambda e: e[1])

    def event_count(self) -> int:
        """Return l: the events with at least ``min_detections`` detections."""
        return sum(1 for e in self.events() if e[3] >= self.model.min_detections)

    def estimate(self, t: float) -> TrackEstimate:
        """Return the estimate at time ``t`` as the contract's plain type."""
        pc, v, tc, var_p, var_v = self.fit()
        p = pc + v * (t - tc)
        vp = var_p + var_v * (t - tc) ** 2
        return TrackEstimate(self.track_id, t, float(p[0]), float(p[1]), float(v[0]),
                             float(v[1]), (vp, 0.0, 0.0, vp), (var_v, 0.0, 0.0, var_v))

    def hypothesis(self, t: float, boundary: Sequence[Sequence[float]],
                   sigmas: float = 2.0) -> Optional[tuple[list[tuple[float, float]], float]]:
        """Return the rest of the line inside S from time ``t``, and its half-width.

        The half-width is ``sigmas`` standard deviations of the position at the far end
        (a band around the line, which is what the planner grows into a C-target). None
        when the predicted position has left S.
        """
        est = self.estimate(t)
        leave = exit_time(np.asarray(boundary), est.x, est.y, est.vx, est.vy)
        if not math.isfinite(leave) or not _inside(boundary, est.x, est.y):
            return None
        far = (est.x + est.vx * leave, est.y + est.vy * leave)
        _, var_far = self.predict(t + leave)
        return [(est.x, est.y), far], sigmas * math.sqrt(var_far)


def _inside(boundary: Sequence[Sequence[float]], x: float, y: float) -> bool:
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    cross = d[:, 0] * (y - a[:, 1]) - d[:, 1] * (x - a[:, 0])
    return bool(np.all(cross >= -1e-9))
