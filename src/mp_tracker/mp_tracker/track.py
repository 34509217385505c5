"""One track: its detections, the straight-line fit and its detection events.

The line is a maximum a posteriori fit of ``p(t) = p_c + v (t - t_c)`` (t_c the mean
detection time, so position and velocity errors are uncorrelated) with isotropic
measurement noise sigma^2 and a prior ``v ~ N(0, sigma_v^2 I)`` from the speed limit: one
detection gives a track whose predicted uncertainty grows as the limit allows, many give a
tight line. Events follow :mod:`mp_tracker.events` (out-of-order detections count right).
The fit and the events are kept until the next detection arrives (the associator asks for
them once per track and sampling instant).
"""

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np

from mp_msgs_py.domain import Detection, TrackEstimate
from mp_tracker.events import counted, Event, events

Fit = tuple[np.ndarray, np.ndarray, float, float, float]


def instant(stamp: float) -> float:
    """Return a detection's sampling instant: its stamp to the microsecond.

    Detections of one sensor and instant are one sample (a target gives at most one).
    """
    return round(stamp, 6)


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
        """Prior std of each velocity component: v_max / sqrt(3).

        That is the root mean square of a speed uniform in [0, v_max], the speed's and not a
        component's: with a uniform heading a component's is v_max / sqrt(6), so this prior's
        variance is twice that model's (found by an outside audit). It is weak once a track has
        a few detections; kept as it is, since every benchmarked run used it: a narrower one is
        a change to the tracker for the mission benchmark to judge.
        """
        return self.v_max / math.sqrt(3.0)


@dataclass
class Track:
    """A hypothesis: the detections assigned to one target."""

    track_id: int
    model: TrackModel
    detections: list[Detection] = field(default_factory=list)
    _keys: set = field(default_factory=set, repr=False)
    _samples: set = field(default_factory=set, repr=False)
    _fit: Optional[Fit] = field(default=None, repr=False)
    _events: Optional[list[Event]] = field(default=None, repr=False)
    _counted: Optional[list[Event]] = field(default=None, repr=False)
    _last: float = field(default=-math.inf, repr=False)
    # The fit's columns (time, position, variance) of the detections so far, grown as they
    # come: a refit reads them, not every detection again. With the list they are of.
    _columns: Optional[tuple] = field(default=None, init=False, repr=False, compare=False)

    def add(self, det: Detection) -> bool:
        """Add a detection; a duplicate (same sensor, time, place) is ignored."""
        key = (det.sensor, round(det.stamp, 9), det.x, det.y)
        if key in self._keys:
            return False
        self._keys.add(key)
        self._samples.add((det.sensor, instant(det.stamp)))
        self.detections.append(det)
        self._last = max(self._last, det.stamp)
        self._fit = self._events = self._counted = None
        return True

    def holds(self, sensor: int, at: float) -> bool:
        """Return whether the track has a detection of ``sensor`` at the instant ``at``."""
        return (sensor, instant(at)) in self._samples

    @property
    def last_time(self) -> float:
        """Time of the newest detection."""
        return self._last

    def fit(self) -> Fit:
        """Return ``(p_c, v, t_c, var_p, var_v)``: the MAP line and its variances."""
        if self._fit is None:
            self._fit = self._compute_fit()
        return self._fit

    def _compute_fit(self) -> Fit:
        columns = self._columns
        if columns is None or columns[0] is not self.detections or \
                len(columns[1]) > len(self.detections):  # new, or its list replaced or cut
            columns = self._columns = (self.detections, [], [], [])
        _, times, points, variances = columns
        for d in self.detections[len(times):]:
            times.append(d.stamp)
            points.append((d.x, d.y))
            variances.append(max(d.covariance[0], 1e-12) if d.covariance[0] > 0 else
                             self.model.sigma ** 2)
        t, xy, var = np.array(times), np.array(points), np.array(variances)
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

    def events(self) -> list[Event]:
        """Return the detection events ``(sensor, start, end, detections)``, by start time."""
        if self._events is None:
            self._events = events([d.sensor for d in self.detections],
                                  [d.stamp for d in self.detections], self.model.event_gap)
        return self._events

    def counted_events(self) -> list[Event]:
        """Return the events with at least ``min_detections`` detections (do not change it).

        Kept until the next detection, as the events are: the deleter asks three times a
        track and update.
        """
        if self._counted is None:
            self._counted = counted(self.events(), self.model.min_detections)
        return self._counted

    def event_count(self) -> int:
        """Return l: the events with at least ``min_detections`` detections."""
        return len(self.counted_events())

    def estimate(self, t: float) -> TrackEstimate:
        """Return the estimate at time ``t`` as the contract's plain type."""
        pc, v, tc, var_p, var_v = self.fit()
        p = pc + v * (t - tc)
        vp = var_p + var_v * (t - tc) ** 2
        return TrackEstimate(self.track_id, t, float(p[0]), float(p[1]), float(v[0]),
                             float(v[1]), (vp, 0.0, 0.0, vp), (var_v, 0.0, 0.0, var_v))
