"""Track-before-detect: detections from several sensors into partial and confirmed tracks.

The pipeline follows Stone Soup's split:

- **associator**: the detections of one sampling instant and one sensor are assigned to the
  tracks by global nearest neighbour (an optimal assignment, scipy's Hungarian solver) on
  ``d^2 + ln det S``, within two gates: the fit (Mahalanobis ``d^2`` of the detection
  against the track's predicted position, chi-square 2 dof) and the kinematic limit (no
  faster than ``v_max`` from the track's nearest detection in time, noise allowed). A track
  takes at most one detection per sensor and instant; overlapping discs give it several.
- **initiator**: a detection left unassigned starts a tentative track.
- **deleter**: a track whose line has left S (its prediction crossed the boundary, with
  ``exit_margin``) or a track without ``min_detections`` detections and no new one for
  ``tentative_timeout`` is deleted.

Status: ``tentative`` (no event counted yet), ``partial`` (0 < l < k), ``confirmed`` (l >= k);
a track keeps its id from its first detection.
"""

from dataclasses import dataclass
import math
from typing import Iterable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from mp_msgs_py.domain import Detection
from mp_tracker.track import _inside, Track, TrackModel

TENTATIVE, PARTIAL, CONFIRMED = 'tentative', 'partial', 'confirmed'


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's parameters (the node's, one to one)."""

    k_confirm: int = 3
    v_max: float = 0.3
    sigma: float = 0.05
    gate: float = 13.8  # chi-square, 2 dof, 99.9 %
    event_gap: float = 1.0
    min_detections: int = 5  # a pass gives dozens; five clutter points in a row are rare
    tentative_timeout: float = 2.0
    exit_margin: float = 1.0

    @classmethod
    def for_scenario(cls, scenario, **overrides) -> 'TrackerConfig':
        """Return the configuration for a scenario: its k, target speed limit and noise."""
        return cls(**{'k_confirm': scenario.k_confirm, 'v_max': scenario.targets.v_max,
                      'sigma': max(scenario.sensing.noise_sigma, 1e-3), **overrides})


class Tracker:
    """Keeps the tracks of one run; feed it detections in any order with :meth:`process`."""

    def __init__(self, config: TrackerConfig, boundary: Sequence[Sequence[float]]):
        self.config = config
        self.boundary = [tuple(p) for p in boundary]
        self.model = TrackModel(config.sigma, config.v_max, config.event_gap,
                                config.min_detections)
        self.tracks: dict[int, Track] = {}
        self.deleted: list[Track] = []
        self._next_id = 0
        self.confirmed_at: dict[int, float] = {}
        self._seen: set = set()

    def status(self, track: Track) -> str:
        """Return a track's status."""
        l = track.event_count()  # noqa: E741 (the paper's l)
        if l >= self.config.k_confirm:
            return CONFIRMED
        return PARTIAL if l > 0 else TENTATIVE

    def process(self, detections: Iterable[Detection]) -> None:
        """Associate detections (grouped by sampling instant, oldest first)."""
        # One assignment per sampling instant and sensor: a target inside two overlapping
        # discs is seen twice at once, and both detections belong to its track.
        groups: dict[tuple[float, int], list[Detection]] = {}
        for d in detections:
            key = (d.sensor, round(d.stamp, 9), d.x, d.y)
            if key in self._seen:
                continue  # a duplicate (re-sent or recorded twice): nothing new
            self._seen.add(key)
            groups.setdefault((round(d.stamp, 6), d.sensor), []).append(d)
        for t, sensor in sorted(groups):
            self._associate(t, groups[(t, sensor)])

    def _associate(self, t: float, dets: list[Detection]) -> None:
        tracks = list(self.tracks.values())
        cost = np.full((len(dets), len(tracks)), np.inf)
        for j, track in enumerate(tracks):
            mean, var = track.predict(t)
            last = min(track.detections, key=lambda d: abs(d.stamp - t))
            reach = self.config.v_max * abs(t - last.stamp) + 4.0 * math.sqrt(
                2.0) * self.config.sigma
            for i, d in enumerate(dets):
                r = max(d.covariance[0], self.config.sigma ** 2)
                s = var + r
                d2 = ((d.x - mean[0]) ** 2 + (d.y - mean[1]) ** 2) / s
                if d2 > self.config.gate or math.hypot(d.x - last.x, d.y - last.y) > reach:
                    continue
                if any(o.sensor == d.sensor and abs(o.stamp - t) < 1e-9
                       for o in track.detections[-20:]):
                    continue  # it has this sensor's detection of this instant already
                cost[i, j] = d2 + 2.0 * math.log(s)
        assigned = set()
        if tracks and dets:
            big = 1e9
            rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, big))
            for i, j in zip(rows, cols):
                if cost[i, j] < big:
                    tracks[j].add(dets[i])
                    assigned.add(i)
        for i, d in enumerate(dets):
            if i not in assigned:
                track = Track(self._next_id, self.model)
                track.add(d)
                self.tracks[track.track_id] = track
                self._next_id += 1
        for track in tracks:
            if track.track_id not in self.confirmed_at and self.status(track) == CONFIRMED:
                self.confirmed_at[track.track_id] = t

    def prune(self, now: float) -> list[Track]:
        """Delete tracks that cannot be real any more; return them."""
        gone = []
        for tid, track in list(self.tracks.items()):
            if len(track.detections) < self.config.min_detections:
                if now - track.last_time > self.config.tentative_timeout:
                    gone.append(tid)
                continue
            est = track.estimate(now)
            ahead = track.estimate(now - self.config.exit_margin)
            if not _inside(self.boundary, ahead.x, ahead.y) and \
                    not _inside(self.boundary, est.x, est.y):
                gone.append(tid)
        out = [self.tracks.pop(tid) for tid in gone]
        self.deleted += out
        return out

    def by_status(self, status: str) -> list[Track]:
        """Return the live tracks of one status, by id."""
        return [t for _, t in sorted(self.tracks.items()) if self.status(t) == status]
