"""The hypothesiser: which detections a track could have made, and at what cost.

After Stone Soup's ``DistanceHypothesiser``: for one track and the detections of one
sampling instant, a hypothesis is a (track, detection) pair that passes two gates, scored
by a distance the associator minimises.

- **fit gate**: the squared Mahalanobis distance ``d^2 = |z - p(t)|^2 / s`` of the
  detection z from the track's predicted position p(t), with ``s = var_p(t) + r`` (the
  prediction's variance per axis plus the measurement's, both isotropic), is at most the
  chi-square quantile ``gate`` (2 dof);
- **reach gate**: the detection is no further from the track's detection nearest in time
  than a target at ``v_max`` can go in between, plus ``4 sqrt(2) sigma`` (four sigmas of
  the noise of two detections' difference, so that a standing target always passes).

The cost is ``d^2 + ln det S`` (S = s I, so ``ln det S = 2 ln s``): the negative log
likelihood up to a constant, so a tight track beats a loose one at the same distance.
"""

from bisect import bisect_left
from dataclasses import dataclass, field
from functools import partial
import math
from typing import Sequence
import weakref

from mp_msgs_py.domain import Detection
from mp_tracker.track import Track

REACH_NOISE = 4.0 * math.sqrt(2.0)
"""The reach gate's noise allowance in measurement sigmas."""


@dataclass(frozen=True)
class Hypothesis:
    """Detection ``detection`` (an index into the instant's detections) is ``track``'s."""

    track: Track
    detection: int
    d2: float
    """Squared Mahalanobis distance of the detection from the prediction."""
    cost: float
    """``d2 + ln det S``: what the associator minimises."""


class _Stamps:
    """A track's detection times in its order, and whether that order is by time."""

    def __init__(self, track: Track, forget):
        self.ref = weakref.ref(track, forget)
        self.detections = track.detections
        self.stamps: list[float] = []
        self.ordered = True

    def update(self) -> None:
        new = [d.stamp for d in self.detections[len(self.stamps):]]
        if self.ordered and new:
            last = self.stamps[-1] if self.stamps else new[0]
            self.ordered = all(a <= b for a, b in zip([last, *new], new))
        self.stamps += new


def _forget(table: dict, key: int, _ref: weakref.ref) -> None:
    table.pop(key, None)


@dataclass(frozen=True)
class Hypothesiser:
    """Scores detections against one track within the fit and reach gates."""

    gate: float
    """Chi-square quantile of the fit gate, 2 dof (13.8: 99.9 %)."""
    v_max: float
    """Speed limit of targets (m/s)."""
    sigma: float
    """Measurement noise (m): the least a detection's variance can be."""
    _stamps: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def hypothesise(self, track: Track, detections: Sequence[Detection],
                    t: float) -> list[Hypothesis]:
        """Return the hypotheses of ``track`` on the detections of instant ``t``."""
        nearest = self.nearest(track, t)
        reach = self.reach(nearest.stamp, t)
        # The reach gate first: most tracks reach none of an instant's detections (they are
        # elsewhere), and then need no prediction.
        near = [i for i, d in enumerate(detections)
                if math.hypot(d.x - nearest.x, d.y - nearest.y) <= reach]
        if not near:
            return []
        mean, var = track.predict(t)
        out = []
        for i in near:
            d2, s = self.distance(mean, var, detections[i])
            if self.in_fit_gate(d2):
                out.append(Hypothesis(track, i, d2, d2 + 2.0 * math.log(s)))
        return out

    def nearest(self, track: Track, t: float) -> Detection:
        """Return the track's detection nearest in time to ``t`` (the first of equals)."""
        key = id(track)
        kept = self._stamps.get(key)
        if kept is None or kept.ref() is not track or kept.detections is not track.detections \
                or len(track.detections) < len(kept.stamps):
            # Forgotten with the track (its id is free again only once the track is gone).
            kept = _Stamps(track, partial(_forget, self._stamps, key))
            self._stamps[key] = kept
        if len(kept.stamps) != len(track.detections):
            kept.update()
        stamps = kept.stamps
        if not kept.ordered or not stamps or t != t:
            return min(track.detections, key=lambda d: abs(d.stamp - t))
        # In time order |stamp - t| falls to the last stamp before t and grows from the
        # first at or after it (rounding is monotonic): the first nearest is one of them.
        i = bisect_left(stamps, t)
        if i == len(stamps) or (i > 0 and abs(stamps[i - 1] - t) <= abs(stamps[i] - t)):
            i -= 1
            while i > 0 and abs(stamps[i - 1] - t) == abs(stamps[i] - t):
                i -= 1
        return track.detections[i]

    def distance(self, mean: Sequence[float], var: float,
                 det: Detection) -> tuple[float, float]:
        """Return ``(d^2, s)``: the Mahalanobis distance and the innovation variance."""
        s = var + max(det.covariance[0], self.sigma ** 2)
        return ((det.x - mean[0]) ** 2 + (det.y - mean[1]) ** 2) / s, s

    def in_fit_gate(self, d2: float) -> bool:
        """Return whether a squared Mahalanobis distance passes the chi-square gate."""
        return d2 <= self.gate

    def reach(self, since: float, t: float) -> float:
        """Return how far (m) a target can be at ``t`` from where it was seen at ``since``."""
        return self.v_max * abs(t - since) + REACH_NOISE * self.sigma
