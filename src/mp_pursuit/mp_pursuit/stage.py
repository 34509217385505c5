"""The pursuit stage: one pursuer's plan, target and the tracks in, its command out.

ROS-free. Its inputs are what arrived since the last step (its odometry, the other robots'
poses, confirmed track estimates, a new plan or target); they are applied in one fixed order
and the controller (:class:`mp_pursuit.pursuer.Pursuer`) is asked for the command at ``t``.
"""

from dataclasses import dataclass, field
from typing import Optional

from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.kinematics import integrate_unicycle, saturate
from mp_msgs_py.scenario import Scenario
from mp_pursuit.pursuer import Command, Pursuer, PursuitConfig


@dataclass
class PursuitInputs:
    """What arrived since the last step."""

    odom: Optional[tuple[float, UnicycleState]] = None
    """This pursuer's latest ``(stamp, state)``."""
    others: dict[int, UnicycleState] = field(default_factory=dict)
    """The other pursuers' latest poses."""
    tracks: list[TrackEstimate] = field(default_factory=list)
    """Confirmed track estimates, in order of arrival."""
    plan: Optional[tuple[float, list[tuple[float, float]]]] = None
    """A new plan ``(stamp, waypoints)``."""
    target: Optional[int] = None
    """A new target track (:data:`mp_msgs_py.names.NO_TARGET`: none)."""


class PursuitStage:
    """The controller of pursuer ``index`` of a scenario."""

    def __init__(self, scenario: Scenario, index: int, config: PursuitConfig = PursuitConfig()):
        if not 0 <= index < len(scenario.pursuers):
            raise ValueError(f'{scenario.source}: has no pursuer {index}')
        self.index = index
        self.spec = scenario.pursuers[index]
        self._radius = {j: p.platform_radius for j, p in enumerate(scenario.pursuers)}
        self.pursuer = Pursuer(self.spec, scenario.boundary, scenario.obstacles, config,
                               config.period(scenario.step))
        self.odom: Optional[tuple[float, UnicycleState]] = None
        self.sent: list[tuple[float, float, float]] = []
        """The commands returned since the odometry's stamp: ``(t, v, w)``."""

    @property
    def config(self) -> PursuitConfig:
        """The controller's parameters."""
        return self.pursuer.config

    @config.setter
    def config(self, config: PursuitConfig) -> None:
        self.pursuer.config = config

    def take(self, inputs: PursuitInputs) -> None:
        """Apply what arrived, in a fixed order (odometry, others, tracks, plan, target)."""
        if inputs.odom is not None:
            self.odom = inputs.odom
        for j, s in sorted(inputs.others.items()):
            self.pursuer.set_other(j, s.x, s.y, self._radius[j])
        for track in inputs.tracks:
            self.pursuer.set_track(track)
        if inputs.plan is not None:
            self.pursuer.set_plan(*inputs.plan)
        if inputs.target is not None:
            self.pursuer.target = inputs.target

    def step(self, t: float, inputs: Optional[PursuitInputs] = None) -> Optional[Command]:
        """Apply ``inputs``; return the command at ``t`` (None before any odometry)."""
        if inputs is not None:
            self.take(inputs)
        if self.odom is None:
            return None
        stamp, s = self.odom
        self._forget(stamp)
        if self.config.predict_pose and stamp < t:
            s = self.predicted(stamp, s, t)
        out = self.pursuer.command(t, stamp, s)
        self.sent.append((t, out.v, out.w))
        if t - stamp > self.config.odom_timeout:  # stopped anyway: keep no long history
            del self.sent[:-1]
        return out

    def _forget(self, stamp: float) -> None:
        """Drop the commands older than the one active at ``stamp`` (stamps only grow)."""
        sent = self.sent
        first = 0
        while first + 1 < len(sent) and sent[first + 1][0] <= stamp:
            first += 1
        del sent[:first]

    def predicted(self, stamp: float, s: UnicycleState, t: float) -> UnicycleState:
        """Return ``s`` (measured at ``stamp``) carried forward to ``t``.

        Each command sent holds until the next (as the sim applies them), saturated as the
        sim saturates it, on the exact arc; before any command the robot stood. Commands
        older than the one active at ``stamp`` are forgotten.
        """
        self._forget(stamp)
        sent = self.sent
        x, y, th, v, w = s.x, s.y, s.theta, s.v, s.w
        moved = False
        for k, (at, cv, cw) in enumerate(sent):
            start, end = max(at, stamp), min(sent[k + 1][0] if k + 1 < len(sent) else t, t)
            if end > start:
                v, w = saturate(cv, cw, self.spec.v_max, self.spec.w_max)
                x, y, th = integrate_unicycle(x, y, th, v, w, end - start)
                moved = True
        if not moved:
            return s
        return UnicycleState(float(x), float(y), float(th), float(v), float(w))
