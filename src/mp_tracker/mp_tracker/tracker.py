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

from collections import deque
from dataclasses import dataclass
import math
from typing import Iterable, Sequence

from mp_msgs_py.config import ConfigError, param, StageConfig
from mp_msgs_py.domain import Detection
from mp_tracker.associator import GnnAssociator
from mp_tracker.deleter import Deleter
from mp_tracker.hypothesiser import Hypothesiser
from mp_tracker.initiator import Initiator
from mp_tracker.track import instant, Track, TrackModel

TENTATIVE, PARTIAL, CONFIRMED = 'tentative', 'partial', 'confirmed'
REPEATS_KEPT = 30.0
"""Seconds (sim time) a detection is remembered so that a repeat of it is dropped; the
stage's ports refuse detections stamped further than 10 s from now (``ports.WINDOW``)."""
DELETED_KEPT = 100
"""The last deleted tracks kept for inspection (``Tracker.deleted``): a run of hours must
not keep every track it ever had."""


@dataclass(frozen=True)
class TrackerConfig(StageConfig):
    """The tracker's parameters, each defined here once.

    ``k_confirm``, ``v_max`` and ``sigma`` have no default: a run's come from its scenario
    (:meth:`for_scenario`; the stage's config, :class:`mp_tracker.stage.TrackerStageConfig`,
    makes them parameters whose 0 takes the scenario's).
    """

    k_confirm: int
    """Detection events to confirm a track (the paper's k)."""
    v_max: float
    """Speed limit of targets for the kinematic gate (m/s)."""
    sigma: float
    """Measurement noise (m) when a detection carries no covariance."""
    gate: float = param(13.8, 'Chi-square fit gate on the Mahalanobis distance, 2 dof (13.8: '
                        '99.9 %)', low=1.0, high=100.0)
    event_gap: float = param(1.0, "A sensor's detections further apart are separate events",
                             unit='s', low=0.01, high=60.0)
    # A pass gives dozens; five clutter points in a row are rare.
    min_detections: int = param(5, 'Detections an event needs to count', low=1, high=1000)
    tentative_timeout: float = param(
        2.0, 'A track without a counted event dies after this long without a detection',
        unit='s', low=0.01, high=600.0)
    exit_margin: float = param(1.0, 'A track is deleted this long after its line left S',
                               unit='s', low=0.0, high=600.0)
    # See mp_tracker.deleter for why these values.
    support_base: float = param(
        10.0, 'A partial or confirmed track without support (a detection of a counted event) '
        'is deleted after this long plus support_per_detection per detection of its counted '
        'events', unit='s', low=0.0, high=600.0)
    support_per_detection: float = param(
        1.0, "Added to support_base per detection of a track's counted events (tuned at "
        '10 Hz sensors)', unit='s', low=0.0, high=60.0)
    support_max: float = param(120.0, 'The most a track may go without support', unit='s',
                               low=0.0, high=3600.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, ok in (('k_confirm', self.k_confirm >= 1), ('v_max', self.v_max > 0.0),
                         ('sigma', self.sigma > 0.0)):
            if not ok:
                raise ConfigError(name, f'must be > 0, got {getattr(self, name)}')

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
        self.deleted: deque[Track] = deque(maxlen=DELETED_KEPT)
        self.confirmed_at: dict[int, float] = {}
        self._seen: set = set()
        self._seen_pruned = -math.inf
        self._status: dict[int, tuple[Track, int, str]] = {}

    def status(self, track: Track) -> str:
        """Return a track's status."""
        # A status depends only on the detections, which a track only gains: a live track's
        # is kept until its count changes (it is asked for every track at every instant).
        n = len(track.detections)
        kept = self._status.get(track.track_id)
        if kept is not None and kept[0] is track and kept[1] == n:
            return kept[2]
        l = track.event_count()  # noqa: E741 (the paper's l)
        out = CONFIRMED if l >= self.config.k_confirm else PARTIAL if l > 0 else TENTATIVE
        if self.tracks.get(track.track_id) is track:
            self._status[track.track_id] = (track, n, out)
        return out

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
            self._status.pop(track.track_id, None)
        self.deleted += out
        # A run of hours must not grow with its length: a detection is remembered only as
        # long as a repeat of it could arrive.
        if now - self._seen_pruned > 0.5 * REPEATS_KEPT:
            self._seen = {key for key in self._seen if key[1] >= now - REPEATS_KEPT}
            self._seen_pruned = now
        return out

    def end(self, track_id: int) -> Track:
        """Delete a live track whose target is known gone (caught); return it."""
        track = self.tracks.pop(track_id)
        self._status.pop(track_id, None)
        self.deleted.append(track)
        return track

    def by_status(self, status: str) -> list[Track]:
        """Return the live tracks of one status, by id."""
        return [t for _, t in sorted(self.tracks.items()) if self.status(t) == status]
