"""The upper-level controller's state over a run: who pursues, observes or detects.

ROS-free: the planner node (and the in-process runner) feed it poses, tracks, event counts
and captures as they come, and ask it to :meth:`Coordinator.replan` at a time; the rules
themselves are in :mod:`mp_planner.assignment`. A replan is due at a fixed rate and at
once on an event that changes what pursuers should do: a newly confirmed track, a capture,
a track gaining an event.
"""

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Optional, TYPE_CHECKING

from mp_msgs_py import names
from mp_msgs_py.cadence import Cadence
from mp_msgs_py.capture import caught_track
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.hypothesis import hypothesis_band
from mp_msgs_py.scenario import Scenario
from mp_planner.assignment import (
    assign_by_time,
    InterceptionTimes,
    nearest_pursuer,
    pick_pursuer,
    plan_free_pursuers,
    PursuerInfo,
    seen_by,
)
from mp_planner.channel import MAX_EXPANSIONS, Weights
from mp_planner.cspace import planning_free_space
from mp_planner.decomposition import Decomposition
from mp_planner.patrol import Patrol
from mp_planner.replan import CellCache
from mp_planner.stations import Station, Stations

if TYPE_CHECKING:
    from mp_planner.stage import PlannerConfig


@dataclass
class Decision:
    """One replan's outcome."""

    t: float
    plans: dict[int, list] = field(default_factory=dict)
    """Waypoints of every pursuer that does not pursue (possibly empty: stay)."""
    modes: dict[int, str] = field(default_factory=dict)
    targets: dict[int, int] = field(default_factory=dict)
    """Every pursuer's target track, :data:`names.NO_TARGET` for none."""
    hypotheses: int = 0
    cells: Optional[Decomposition] = None
    """The decomposition the plans were made on (an observer's, else the first pursuer's)."""
    notes: list[str] = field(default_factory=list)
    """What changed, in words, for the log."""


class Coordinator:
    """Keeps the assignments and observers of a run and decides at each replan."""

    def __init__(self, scenario: Scenario, config: 'PlannerConfig'):
        self.scenario = scenario
        self.config = config
        self.strategy = config.strategy or scenario.strategy
        """The strategy played: the parameter's, else the scenario's."""
        self.hypothesis_events = config.hypothesis_events
        self.track_timeout = config.track_timeout
        self._cadence = Cadence(1.0 / config.replan_rate)
        self._weights = Weights(scenario.w1, scenario.w2, scenario.w3)
        rho = max(p.platform_radius for p in scenario.pursuers)
        self._free = planning_free_space(scenario.boundary, scenario.obstacles, rho)
        self.poses: dict[int, UnicycleState] = {}
        self.partial: dict[int, TrackEstimate] = {}
        self.confirmed: dict[int, TrackEstimate] = {}
        self.events: dict[int, int] = {}
        self.assigned: dict[int, int] = {}  # pursuer -> track it pursues
        self._observing: dict[int, tuple[int, int]] = {}  # pursuer -> (track, events then)
        self.captured: set[int] = set()
        self.modes = dict.fromkeys(range(len(scenario.pursuers)), 'detect')
        self.targets = dict.fromkeys(range(len(scenario.pursuers)), names.NO_TARGET)
        self._dirty = False
        self.replans = 0
        self.cells = CellCache(config.cell_cache)
        self._stations: Optional[Stations] = None  # the catch strategy's, made on first use
        self._patrol: Optional[Patrol] = None

    def set_pose(self, index: int, state: UnicycleState) -> None:
        """Record pursuer ``index``'s latest state."""
        self.poses[index] = state

    def set_track(self, track: TrackEstimate, confirmed: bool) -> None:
        """Record a track estimate; a track newly confirmed makes a replan due."""
        if confirmed:
            if track.track_id not in self.confirmed:
                self._dirty = True
            self.partial.pop(track.track_id, None)
            self.confirmed[track.track_id] = track
        else:
            self.partial[track.track_id] = track

    def set_events(self, events: dict[int, int]) -> None:
        """Record the tracks' event counts; a track gaining an event makes a replan due."""
        if any(n > self.events.get(tid, 0) for tid, n in events.items()):
            self._dirty = True
        self.events = dict(events)

    def capture(self, index: int, at: Optional[tuple[float, float, float]] = None
                ) -> int | None:
        """Record that pursuer ``index`` captured a target; return the track it was.

        The pursuer's own track when it pursued one. A pursuer that catches a target it was
        not after (passing by) names no track: with ``at = (t, x, y)``, where and when the
        capture happened, the partial or confirmed track predicted nearest there
        (:func:`mp_msgs_py.capture.caught_track`, the tracker's rule too) is taken as caught,
        and the pursuer chasing it is freed.
        """
        track = self.assigned.pop(index, None)
        if track is None and at is not None:
            t, x, y = at
            track = caught_track({tid: tr.at(t) for tid, tr in
                                  {**self.partial, **self.confirmed}.items()
                                  if tid not in self.captured}, x, y)
            if track is not None:
                for i in [i for i, tid in self.assigned.items() if tid == track]:
                    del self.assigned[i]
        if track is not None:
            self.captured.add(track)
        self._dirty = True
        return track

    def due(self, t: float) -> bool:
        """Return whether a replan is due at ``t`` (the rate, or an event since the last)."""
        if len(self.poses) < len(self.scenario.pursuers):
            return False
        on_rate = self._cadence.due(t)
        return on_rate or self._dirty

    def replan(self, t: float) -> Decision:
        """Decide every pursuer's mode, target and plan at time ``t``."""
        self._dirty = False
        out = Decision(t)
        sc = self.scenario
        for store in (self.partial, self.confirmed):
            for tid in [tid for tid, tr in store.items() if t - tr.stamp > self.track_timeout]:
                del store[tid]
        for i, tid in list(self.assigned.items()):
            if tid not in self.confirmed and tid not in self.partial:
                del self.assigned[i]
                out.notes.append(f'pursuer_{i}: track_{tid} lost or left S: back to detection')
        info = {i: PursuerInfo(s.x, s.y, s.theta, p.sensor_radius, p.v_max, p.w_max)
                for i, (s, p) in enumerate(zip([self.poses[i] for i in range(len(sc.pursuers))],
                                               sc.pursuers))}
        taken = set(self.assigned.values()) | self.captured
        strategy = self.strategy
        if strategy == 'catch':
            self._assign_together(t, info, out)
        for tid, track in sorted(self.confirmed.items()):
            if tid in taken or strategy in ('static', 'catch'):
                continue
            free = {i: p for i, p in info.items() if i not in self.assigned}
            if strategy == 'greedy':
                pick = nearest_pursuer(_at(track, t), free)
                why = f'{pick[1]:.1f} m away' if pick is not None else ''
            else:
                pick = pick_pursuer(_at(track, t), free, sc.boundary)
                why = f'predicted interception in {pick[1]:.1f} s' if pick is not None else ''
            if pick is not None:
                self.assigned[pick[0]] = tid
                out.notes.append(f'track_{tid} confirmed: pursuer_{pick[0]} pursues it '
                                 f'({why})')
        hyps, current = [], []
        # Only the paper's method observes hypothesised tracks (the baselines stay put).
        for tid, track in sorted(self.partial.items() if strategy == 'paper' else ()):
            if self.events.get(tid, 0) >= self.hypothesis_events:
                hyp = hypothesis_band(track, sc.boundary, t)
                if hyp is not None:
                    hyps.append(hyp)
                    current.append(_at(track, t))
        free = {i: p for i, p in info.items() if i not in self.assigned}
        # An observer stays committed until its track gains an event, or is confirmed or lost.
        live = {h.track_id for h in hyps}
        self._observing = {i: (tid, n) for i, (tid, n) in self._observing.items()
                           if i in free and tid in live and self.events.get(tid, 0) == n}
        stations = {}
        if strategy == 'catch':
            # The others are re-placed for coverage whenever the team changes: no observers.
            c = self.config
            where = {i: (p.x, p.y) for i, p in info.items()}
            if c.detection == 'patrol':
                if self._patrol is None:
                    self._patrol = Patrol(self._free)
                stations = {i: Station(w[-1], tuple(w), 0.0)
                            for i, w in self._patrol.plans(where, sorted(free)).items()}
            else:
                if self._stations is None:
                    self._stations = Stations(sc.boundary, self._free)
                stations = self._stations.choose(
                    where, {i: p.sensor_radius for i, p in info.items()}, sorted(free),
                    c.station_k, c.station_weight, self._weights.w3)
            plans = {}
        else:
            plans = plan_free_pursuers(
                sc.boundary, self._free, free, list(info.values()), hyps, sc.k_coverage,
                self._weights, seen_by(free, current),
                {i: tid for i, (tid, _) in self._observing.items()}, self.cells) \
                if free and strategy == 'paper' else {}
        cut = [f'pursuer_{i}' for i, plan in sorted(plans.items()) if not plan.channel.exact]
        if cut:
            out.notes.append(f'{", ".join(cut)}: channel search stopped at {MAX_EXPANSIONS} '
                             'paths expanded: the best channel found, not proven the maximum')
        for i, plan in plans.items():
            if plan.channel.credited and i not in self._observing:
                tid = min(plan.channel.credited)
                self._observing[i] = (tid, self.events.get(tid, 0))
            elif not plan.channel.credited:
                self._observing.pop(i, None)
        for i in info:
            if i in self.assigned:
                mode, target = 'pursue', self.assigned[i]
            elif i in stations:
                out.plans[i], mode, target = list(stations[i].waypoints), 'detect', names.NO_TARGET
            else:
                plan = plans.get(i)
                out.plans[i] = list(plan.waypoints) if plan is not None else []
                mode = 'observe' if plan is not None and plan.channel.credited else 'detect'
                target = names.NO_TARGET
            if self.modes[i] != mode:
                out.notes.append(f'pursuer_{i}: {mode}'
                                 f'{f" track_{target}" if target >= 0 else ""}')
            self.modes[i], self.targets[i] = mode, target
        out.modes, out.targets = dict(self.modes), dict(self.targets)
        if plans:
            shown = min(plans, key=lambda i: (not plans[i].channel.credited, i))
            out.cells = plans[shown].decomposition
        out.hypotheses = len(hyps)
        self.replans += 1
        return out


    def pursuable(self) -> dict[int, TrackEstimate]:
        """Return the tracks the catch strategy may pursue: confirmed, or tight enough.

        A partial track with ``pursue_events`` events whose velocity is known to within
        ``pursue_speed_std`` is a target's line, not clutter (clutter rarely lines up five
        times in a row, and never at a steady speed for long).
        """
        c = self.config
        out = {tid: tr for tid, tr in self.confirmed.items() if tid not in self.captured}
        for tid, tr in self.partial.items():
            std = math.sqrt(max(tr.velocity_cov[0], tr.velocity_cov[3], 0.0))
            if tid not in self.captured and self.events.get(tid, 0) >= c.pursue_events \
                    and std <= c.pursue_speed_std:
                out[tid] = tr
        return out

    def _assign_together(self, t: float, info: dict[int, PursuerInfo], out: Decision) -> None:
        """Assign pursuers to pursuable tracks as one problem (Hungarian on interception times).

        A pursuit goes on until its track is captured or lost, except that a pursuer that
        became free takes it over when that is ``reassign_gain`` seconds faster.
        """
        tracks = self.pursuable()
        # Pursuits of tracks no longer pursuable (a partial track's line loosened) end.
        for i, tid in list(self.assigned.items()):
            if tid not in tracks and tid not in self.confirmed:
                del self.assigned[i]
        times = InterceptionTimes({tid: _at(tr, t) for tid, tr in tracks.items()}, info,
                                  self.scenario.boundary)
        # What the rules below read, unless a takeover frees a pursuer: solved in one go.
        free = [j for j in sorted(info) if j not in self.assigned]
        times.prefetch([(i, tid) for i, tid in self.assigned.items() if (i, tid) in times] +
                       [(j, tid) for tid in sorted(tracks) for j in free])
        for i, tid in list(self.assigned.items()):
            now = times[(i, tid)] if (i, tid) in times else math.inf
            free = [j for j in info if j not in self.assigned]
            best = min(free, key=lambda j: times[(j, tid)], default=None)
            if best is not None and times[(best, tid)] < now - self.config.reassign_gain:
                del self.assigned[i]
                self.assigned[best] = tid
                out.notes.append(f'track_{tid}: pursuer_{best} takes over from pursuer_{i} '
                                 f'({times[(best, tid)]:.1f} s instead of {now:.1f} s)')
        free = [i for i in sorted(info) if i not in self.assigned]
        open_tracks = [tid for tid in sorted(tracks) if tid not in self.assigned.values()]
        for i, tid in assign_by_time(free, open_tracks, times):
            self.assigned[i] = tid
            out.notes.append(f'track_{tid} pursued by pursuer_{i} (predicted interception in '
                             f'{times[(i, tid)]:.1f} s)')


def _at(track: TrackEstimate, t: float) -> TrackEstimate:
    """Return the track estimate moved to time ``t`` (its line, covariance as published)."""
    x, y = track.at(t)
    return dataclasses.replace(track, stamp=t, x=x, y=y)
