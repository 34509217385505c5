"""The simulated world: pursuers, evaders, sensors, captures, collisions, one step at a time.

Time is kept as an integer step count (t = n * dt), so long runs do not drift and a seed
reproduces every event exactly. Evaders pass over obstacles; obstacles block robots only.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

from mp_msgs_py.domain import Capture, Collision, TargetState, UnicycleState
from mp_msgs_py.kinematics import integrate_unicycle, saturate
from mp_msgs_py.scenario import Scenario
from mp_sim.collision import CollisionChecker, overlaps, pursuer_hits
from mp_sim.evaders import Evader, scenario_evaders
from mp_sim.sensing import LabelledDetection, sense


@dataclass
class StepEvents:
    """What happened during one step, stamped with the time at its end."""

    t: float
    sampled: bool = False
    detections: list[LabelledDetection] = field(default_factory=list)
    entered: list[int] = field(default_factory=list)
    exits: list[TargetState] = field(default_factory=list)
    captures: list[tuple[Capture, TargetState]] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)


class World:
    """Ground truth of a scenario, advanced by :meth:`step` with each pursuer's (v, w)."""

    def __init__(self, scenario: Scenario, evaders: Optional[Sequence[Evader]] = None,
                 captures: bool = True):
        self.scenario = scenario
        self.captures = captures
        """Whether targets can be captured (off: a detection-only run, targets never stop)."""
        p = scenario.pursuers
        self.dt = scenario.step
        self.steps = 0
        self.x = np.array([s.x for s in p])
        self.y = np.array([s.y for s in p])
        self.theta = np.array([s.theta for s in p])
        self.v = np.zeros(len(p))
        self.w = np.zeros(len(p))
        self.v_max = np.array([s.v_max for s in p])
        self.w_max = np.array([s.w_max for s in p])
        self.platform_radius = np.array([s.platform_radius for s in p])
        self.sensor_radius = np.array([s.sensor_radius for s in p])
        self.distance = np.zeros(len(p))
        self.evaders = list(scenario_evaders(scenario) if evaders is None else evaders)
        self.active: dict[int, Evader] = {}
        self.captured: dict[int, Capture] = {}
        self.exited: set[int] = set()
        self._pending = sorted(self.evaders, key=lambda e: e.t_enter)
        self._close_since: dict[int, float] = {}
        self._contact = [False] * len(p)
        self._checker = CollisionChecker(scenario.boundary, scenario.obstacles)
        # The last positions checked and what they touch: a function of the positions alone
        # (the platforms and the map do not change), and most steps nobody moves.
        self._checked: tuple = (None, None, None)
        self._sample_every = max(1, round(1.0 / (scenario.sensing.rate * self.dt)))
        self._rng = np.random.default_rng(scenario.seed)

    @property
    def t(self) -> float:
        """Simulation time in seconds."""
        return self.steps * self.dt

    @property
    def finished(self) -> bool:
        """True once the scenario's duration has been simulated."""
        return self.t >= self.scenario.duration - 1e-9

    def pursuer_states(self) -> list[UnicycleState]:
        """Return every pursuer's pose and the inputs applied during the last step."""
        return [UnicycleState(a, b, c, d, e) for a, b, c, d, e in zip(
            self.x.tolist(), self.y.tolist(), self.theta.tolist(), self.v.tolist(),
            self.w.tolist())]

    def target_states(self) -> list[TargetState]:
        """Return the targets inside S now, by id."""
        t = self.t
        out = []
        for tid in sorted(self.active):
            e = self.active[tid]
            x, y = e.at(t)
            out.append(TargetState(tid, t, x, y, e.vx, e.vy))
        return out

    def step(self, v_cmd: Sequence[float], w_cmd: Sequence[float]) -> StepEvents:
        """Apply the (saturated) inputs for one step and return what happened."""
        v, w = saturate(np.asarray(v_cmd, dtype=float), np.asarray(w_cmd, dtype=float),
                        self.v_max, self.w_max)
        nx, ny, nth = integrate_unicycle(self.x, self.y, self.theta, v, w, self.dt)
        self.steps += 1
        ev = StepEvents(self.t)
        self._move_pursuers(nx, ny, nth, v, w, ev)
        self._update_targets(ev)
        if self.captures:
            self._update_captures(ev)
        if self.steps % self._sample_every == 0:
            ev.sampled = True
            targets = self.target_states()
            ev.detections = sense(
                ev.t, self.scenario.sensing, np.stack([self.x, self.y], axis=1),
                self.sensor_radius, np.array([s.target_id for s in targets], dtype=int),
                np.array([(s.x, s.y) for s in targets]), self._rng)
        return ev

    def _move_pursuers(self, nx: np.ndarray, ny: np.ndarray, nth: np.ndarray, v: np.ndarray,
                       w: np.ndarray, ev: StepEvents) -> None:
        new_xy = np.stack([nx, ny], axis=1)
        at = new_xy.tobytes()  # the bits: -0.0 is not taken for 0.0
        if at == self._checked[0]:
            static, pairs = self._checked[1:]
        else:
            static = self._checker.static_hits(nx, ny, self.platform_radius)
            pairs = overlaps(new_xy, self.platform_radius)
            self._checked = (at, static, pairs)
        # Valid until a pursuer is held back (new_xy changes): then pair by pair again.
        if not pairs.any() and all(hit is None for hit in static):
            # Nobody touches anything (most steps): every pursuer moves, as the loop below
            # would move each (the same distance, math.hypot of the same differences).
            self._contact = [False] * len(nx)
            self.distance += [math.hypot(a, b) for a, b in zip((nx - self.x).tolist(),
                                                               (ny - self.y).tolist())]
            self.x[:], self.y[:], self.theta[:] = nx, ny, nth
            self.v[:], self.w[:] = v, w
            return
        for i in range(len(nx)):
            other = static[i]
            if other is None:
                if pairs is not None:
                    hits = np.flatnonzero(pairs[i])
                    j = int(hits[0]) if len(hits) else None
                else:
                    j = pursuer_hits(new_xy, self.platform_radius, i)
                other = None if j is None else f'pursuer_{j}'
            if other is None:
                self._contact[i] = False
                self.distance[i] += math.hypot(nx[i] - self.x[i], ny[i] - self.y[i])
                self.x[i], self.y[i], self.theta[i] = nx[i], ny[i], nth[i]
                self.v[i], self.w[i] = v[i], w[i]
                continue
            # The platform would touch something: it stops where it is.
            new_xy[i] = (self.x[i], self.y[i])
            pairs = None
            self.v[i] = self.w[i] = 0.0
            if not self._contact[i]:
                ev.collisions.append(Collision(ev.t, i, other, float(self.x[i]),
                                               float(self.y[i])))
            self._contact[i] = True

    def _update_targets(self, ev: StepEvents) -> None:
        t = ev.t
        while self._pending and self._pending[0].t_enter <= t + 1e-12:
            e = self._pending.pop(0)
            if e.t_exit > t:
                self.active[e.target_id] = e
                ev.entered.append(e.target_id)
        for tid in [tid for tid, e in self.active.items() if e.t_exit <= t]:
            e = self.active.pop(tid)
            x, y = e.at(e.t_exit)
            ev.exits.append(TargetState(tid, e.t_exit, x, y, e.vx, e.vy))
            self.exited.add(tid)
            self._close_since.pop(tid, None)

    def _update_captures(self, ev: StepEvents) -> None:
        sc = self.scenario
        targets = self.target_states()
        if not targets:
            return
        # Every target's distances at once: row k is what np.hypot gives for target k alone.
        d = np.hypot(self.x[None, :] - np.array([s.x for s in targets])[:, None],
                     self.y[None, :] - np.array([s.y for s in targets])[:, None])
        nearest_of = np.argmin(d, axis=1).tolist()
        for k, target in enumerate(targets):
            nearest = nearest_of[k]
            if d[k, nearest] >= sc.capture_threshold:
                self._close_since.pop(target.target_id, None)
                continue
            since = self._close_since.setdefault(target.target_id, ev.t)
            if ev.t - since >= sc.capture_timeframe - 1e-9:
                cap = Capture(ev.t, target.target_id, nearest, target.x, target.y)
                self.captured[target.target_id] = cap
                del self.active[target.target_id]
                del self._close_since[target.target_id]
                ev.captures.append((cap, target))
