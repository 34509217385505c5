"""Track-before-detect: detections from several sensors into partial and confirmed tracks.

The tracker composes the parts of Stone Soup's split, each in its own module:

- :mod:`~mp_tracker.hypothesiser`: the fit gate (chi-square on the Mahalanobis ``d^2``) and
  the kinematic reach gate, cost ``d^2 + ln det S``;
- :mod:`~mp_tracker.associator`: global nearest neighbour (an optimal assignment) of the
  detections of one sampling instant and one sensor; a track takes at most one detection
  per sensor and instant, so overlapping discs give it several;
- :mod:`~mp_tracker.initiator`: a detection left unassigned starts a tentative track;
- :mod:`~mp_tracker.deleter`: a track whose line has left S, a tentative one idle for
  ``tentative_timeout``, or one without support for longer than its evidence allows.

Status: ``tentative`` (no event counted yet), ``partial`` (0 < l < k), ``confirmed`` (l >= k);
a track keeps its id from its first detection. Detections may come in any order and
repeated: a repeat is dropped, and each instant and sensor is associated once.
"""

from dataclasses import dataclass
from typing import Iterable, Sequence

from mp_msgs_py.domain import Detection
from mp_tracker.associator import GnnAssociator
from mp_tracker.deleter import Deleter
from mp_tracker.hypothesiser import Hypothesiser
from mp_tracker.initiator import Initiator
from mp_tracker.track import instant, Track, TrackModel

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
    # Without support (a counted event's detection), a partial or confirmed track lives
    # support_base + support_per_detection * (detections in its events) s, at most
    # support_max s: see mp_tracker.deleter for why these values.
    support_base: float = 10.0
    support_per_detection: float = 1.0
    support_max: float = 120.0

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
        self.hypothesiser = Hypothesiser(config.gate, config.v_max, config.sigma)
        self.associator = GnnAssociator(self.hypothesiser)
        self.initiator = Initiator(self.model)
        self.deleter = Deleter(
            tuple(self.boundary), config.min_detections, config.event_gap,
            config.tentative_timeout, config.exit_margin, config.support_base,
            config.support_per_detection, config.support_max)
        self.tracks: dict[int, Track] = {}
        self.deleted: list[Track] = []
        self.confirmed_at: dict[int, float] = {}
        self._seen: set = set()

    def status(self, track: Track) -> str:
        """Return a track's status."""
        l = track.event_count()  # noqa: E741 (the paper's l)
        if l >= self.config.k_confirm:
            return CONFIRMED
        return PARTIAL if l > 0 else TENTATIVE

    def process(self, detections: Iterable[Detection]) -> None:
        """Associate detections (grouped by sampling instant and sensor, oldest first)."""
        # One assignment per sampling instant and sensor: a target inside two overlapping
        # discs is seen twice at once, and both detections belong to its track.
        groups: dict[tuple[float, int], list[Detection]] = {}
        for d in detections:
            key = (d.sensor, round(d.stamp, 9), d.x, d.y)
            if key in self._seen:
                continue  # a duplicate (re-sent or recorded twice): nothing new
            self._seen.add(key)
            groups.setdefault((instant(d.stamp), d.sensor), []).append(d)
        for t, sensor in sorted(groups):
            self._update(t, groups[(t, sensor)])

    def _update(self, t: float, dets: list[Detection]) -> None:
        tracks = list(self.tracks.values())
        assigned = self.associator.associate(tracks, dets, t)
        for i, track in assigned.items():
            track.add(dets[i])
        for track in self.initiator.initiate(d for i, d in enumerate(dets)
                                             if i not in assigned):
            self.tracks[track.track_id] = track
        for track in tracks:
            if track.track_id not in self.confirmed_at and self.status(track) == CONFIRMED:
                self.confirmed_at[track.track_id] = t

    def prune(self, now: float) -> list[Track]:
        """Delete tracks that cannot be real any more; return them."""
        out = self.deleter.delete_tracks(list(self.tracks.values()), now)
        for track in out:
            del self.tracks[track.track_id]
        self.deleted += out
        return out

    def by_status(self, status: str) -> list[Track]:
        """Return the live tracks of one status, by id."""
        return [t for _, t in sorted(self.tracks.items()) if self.status(t) == status]
