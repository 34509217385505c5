"""The planner stage: the paper's upper-level controller, for every pursuer at once.

ROS-free. Its inputs are what arrived since the last step: the pursuers' poses, captures,
track estimates (partial or confirmed) and the tracks' event counts; they are applied in one
fixed order, so that the outcome does not depend on the order of arrival. When a replan is
due (:meth:`mp_planner.coordinator.Coordinator.due`) it returns the
:class:`~mp_planner.coordinator.Decision`: every pursuer's mode, target and plan.
"""

from dataclasses import dataclass, field
from typing import Optional

from mp_msgs_py.config import param, StageConfig
from mp_msgs_py.domain import Capture, TrackEstimate, UnicycleState
from mp_msgs_py.scenario import Scenario, STRATEGIES
from mp_planner.coordinator import Coordinator, Decision


@dataclass(frozen=True)
class PlannerConfig(StageConfig):
    """Parameters of the planner stage (the ``planner`` node's, one to one)."""

    replan_rate: float = param(
        1.0, 'Replans per simulated second, plus one at once on an event (a track confirmed '
        'or gaining an event, a capture)', unit='Hz', low=0.01, high=100.0)
    hypothesis_events: int = param(
        2, 'Events after which a partial track is hypothesised and observed', low=1,
        high=100)
    track_timeout: float = param(
        1.5, 'A track not updated for this long is forgotten', unit='s', low=0.1,
        high=600.0)
    cell_cache: int = param(
        16, "Decompositions (and their cells' heading intervals) kept between replans, by "
        "sensor radius and hypotheses, with each pursuer's last 4 plans; 0 keeps none",
        low=0, high=100000)
    strategy: str = param(
        '', "How the pursuers are used (empty: the scenario's strategy field, catch when it "
        "names none): paper (the paper's method: observe hypothesised "
        'tracks, re-place for coverage, the shortest predicted interception pursues), static '
        '(the sensors never move and nobody pursues: detection only), greedy (the nearest '
        'free pursuer chases each confirmed track; no observers, no coverage term), catch '
        '(pursue a track as soon as its line is tight, the pursuers assigned together by '
        'interception time; the others re-placed for coverage whenever the team changes)',
        choices=('', *STRATEGIES))
    pursue_events: int = param(
        1, 'catch: detection events after which a track is pursued (the tracker confirms '
        'after k_confirm; the paper pursues only then)', low=1, high=100)
    pursue_speed_std: float = param(
        0.05, 'catch: a partial track is pursued only when the standard deviation of its '
        'velocity (per axis) is at most this: a tight line, not clutter or a fragment',
        unit='m/s', low=0.0, high=10.0)
    detection: str = param(
        'patrol', 'catch: what the pursuers not pursuing do: patrol (sweep strips of S back '
        'and forth: a moving disc meets more lines) or station (park where the coverage '
        'P_S^station_k is largest)', choices=('patrol', 'station'))
    station_k: int = param(
        1, 'catch: the k of the coverage P_S^k that the pursuers not pursuing are re-placed '
        'to maximise (1: detect as many targets as possible once)', low=1, high=10)
    station_weight: float = param(
        20.0, 'catch: weight of the coverage gain against the distance driven (per metre) '
        'when re-placing a pursuer', low=0.0, high=1e6)
    reassign_gain: float = param(
        2.0, 'catch: a pursuit is handed to a pursuer that became free when that shortens '
        'the predicted interception by more than this', unit='s', low=0.0, high=1e6)


@dataclass
class PlannerInputs:
    """What arrived since the last step."""

    poses: dict[int, UnicycleState] = field(default_factory=dict)
    """Pursuer -> its latest pose."""
    captures: list[Capture] = field(default_factory=list)
    """The captures reported (by the capturing pursuer, with where and when)."""
    tracks: list[tuple[TrackEstimate, bool]] = field(default_factory=list)
    """Track estimates, with whether they are confirmed, in order of arrival."""
    events: Optional[dict[int, int]] = None
    """The latest event counts (track id -> l), if any arrived."""


class PlannerStage:
    """Keeps the coordinator of a run and asks it to decide when a replan is due."""

    def __init__(self, scenario: Scenario, config: PlannerConfig = PlannerConfig()):
        self.config = config
        self.coordinator = Coordinator(scenario, config)

    def step(self, t: float, inputs: Optional[PlannerInputs] = None) -> Optional[Decision]:
        """Apply ``inputs``; return the decision at ``t`` if a replan is due, else None."""
        c = self.coordinator
        notes = []
        if inputs is not None:
            for i, pose in sorted(inputs.poses.items()):
                c.set_pose(i, pose)
            for cap in inputs.captures:
                track = c.capture(cap.pursuer, (cap.stamp, cap.x, cap.y))
                if track is not None:
                    notes.append(f'pursuer_{cap.pursuer} captured track_{track} '
                                 f'(target_{cap.target_id}): back to detection')
            for estimate, confirmed in inputs.tracks:
                c.set_track(estimate, confirmed)
            if inputs.events is not None:
                c.set_events(inputs.events)
        if not c.due(t):
            return None
        decision = c.replan(t)
        decision.notes[:0] = notes
        return decision
