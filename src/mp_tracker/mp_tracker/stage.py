"""The tracker stage: every sensor's detections and the captures in, tracks out.

ROS-free. Detections are taken as they come; at ``update_rate`` (on the steps a
:class:`mp_msgs_py.cadence.Cadence` picks, so a node and the in-process runner update on the
same steps) those stamped up to now are associated, the track of each target caught since
the last update is ended (:func:`mp_msgs_py.capture.caught_track`), dead tracks are deleted,
and the live tracks are estimated at now.
"""

from dataclasses import dataclass, field, fields
from typing import Optional

from mp_msgs_py.cadence import Cadence
from mp_msgs_py.capture import caught_track
from mp_msgs_py.config import param, StageConfig
from mp_msgs_py.domain import Capture, Detection, TrackEstimate
from mp_msgs_py.scenario import Scenario
from mp_tracker.tracker import CONFIRMED, PARTIAL, TENTATIVE, Tracker, TrackerConfig

FROM_SCENARIO = 0
"""The value of ``k_confirm``, ``v_max`` and ``sigma`` that takes the scenario's."""
SCENARIO_GIVEN = ('k_confirm', 'v_max', 'sigma')


@dataclass(frozen=True)
class TrackerStageConfig(TrackerConfig):
    """Parameters of the tracker stage (the ``tracker`` node's, one to one).

    The core's (:class:`~mp_tracker.tracker.TrackerConfig`, where each is defined), its
    update rate, and the three a scenario gives, as parameters whose 0 takes the scenario's.
    """

    k_confirm: int = param(FROM_SCENARIO, 'Detection events to confirm a track; 0 takes the '
                           "scenario's tracking.k_confirm", low=0, high=100)
    v_max: float = param(float(FROM_SCENARIO), 'Speed limit of targets for the kinematic gate;'
                         " 0 takes the scenario's targets.v_max", unit='m/s', low=0.0,
                         high=100.0)
    sigma: float = param(float(FROM_SCENARIO), 'Measurement noise when a detection carries no '
                         "covariance; 0 takes the scenario's sensing.noise_sigma", unit='m',
                         low=0.0, high=10.0)
    update_rate: float = param(10.0, 'Track updates (association, deletion, estimates '
                               'published) per simulated second', unit='Hz', low=0.1,
                               high=1000.0)
    max_detections: int = param(
        20, 'Most detections taken from one sensor per sampling instant (its stamp on the '
        "sensor's 1/sensing.rate grid); more are dropped and counted, so a flood cannot grow "
        'the tracks without bound', low=1, high=100000)

    def __post_init__(self) -> None:
        StageConfig.__post_init__(self)  # 0 is allowed here: it means the scenario's

    def tracker_config(self, scenario: Scenario) -> TrackerConfig:
        """Return the core's configuration: these values, 0s replaced by the scenario's."""
        core = {f.name: getattr(self, f.name) for f in fields(TrackerConfig)}
        return TrackerConfig.for_scenario(scenario, **{
            name: value for name, value in core.items()
            if name not in SCENARIO_GIVEN or value != FROM_SCENARIO})


@dataclass
class TrackerInputs:
    """Detections and captures that arrived since the last step."""

    detections: list[Detection] = field(default_factory=list)
    captures: list[Capture] = field(default_factory=list)
    """Targets caught (by whom, where, when): each one's track is ended."""


@dataclass
class TrackerOutputs:
    """One update: the live tracks by status, estimated at ``t``, and their event counts."""

    t: float
    partial: list[TrackEstimate]
    confirmed: list[TrackEstimate]
    events: dict[int, int]
    """Track id -> l, for every partial and confirmed track."""
    notes: list[str] = field(default_factory=list)
    """What changed, in words, for the log."""


class TrackerStage:
    """Associates detections into tracks and reports them by status at its rate."""

    def __init__(self, scenario: Scenario, config: TrackerStageConfig = TrackerStageConfig()):
        self.config = config
        self.tracker = Tracker(config.tracker_config(scenario), scenario.boundary)
        self._cadence = Cadence(1.0 / config.update_rate)
        self._pending: list[Detection] = []
        self._caught: list[Capture] = []
        self._announced: dict[int, str] = {}

    @property
    def k_confirm(self) -> int:
        """Events that confirm a track (the scenario's unless overridden)."""
        return self.tracker.config.k_confirm

    def step(self, t: float, inputs: Optional[TrackerInputs] = None) -> Optional[TrackerOutputs]:
        """Take ``inputs``; if an update is due at ``t``, update and return the tracks."""
        if inputs is not None:
            self._pending += inputs.detections
            self._caught += inputs.captures
        if not self._cadence.due(t):
            return None
        # A detection stamped later than now waits for the update at or after its stamp.
        ready = [d for d in self._pending if d.stamp <= t + 1e-9]
        self._pending = [d for d in self._pending if d.stamp > t + 1e-9]
        tr = self.tracker
        tr.process(ready)
        out = TrackerOutputs(t, [], [], {})
        # A caught target's track ends with it, rather than live on unsupported (up to
        # support_max) as if its target could still be there.
        caught, self._caught = self._caught, []
        for cap in sorted(caught, key=lambda c: (c.stamp, c.pursuer)):
            est = {tid: track.estimate(cap.stamp) for tid, track in tr.tracks.items()
                   if tr.status(track) != TENTATIVE}
            tid = caught_track({k: (e.x, e.y) for k, e in est.items()}, cap.x, cap.y)
            if tid is not None:
                tr.end(tid)
                self._announced.pop(tid, None)
                out.notes.append(f'track_{tid} ended: its target was caught by '
                                 f'pursuer_{cap.pursuer} at t={cap.stamp:.2f} s')
        for gone in tr.prune(t):
            if self._announced.pop(gone.track_id, None) is not None:
                out.notes.append(f'track_{gone.track_id} deleted (left S or lost)')
        for status, into in ((PARTIAL, out.partial), (CONFIRMED, out.confirmed)):
            for track in tr.by_status(status):
                into.append(track.estimate(t))
                if self._announced.get(track.track_id) != status:
                    self._announced[track.track_id] = status
                    out.notes.append(f'track_{track.track_id} {status}: '
                                     f'{track.event_count()} of {self.k_confirm} events at '
                                     f't={t:.2f} s')
        out.events = {track.track_id: track.event_count() for track in tr.tracks.values()
                      if tr.status(track) != TENTATIVE}
        return out
