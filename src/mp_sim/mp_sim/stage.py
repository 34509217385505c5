"""The sim stage: the world advanced one step by the pursuers' last commands.

ROS-free. Its inputs are the commands received since the last step (each stamped with the
sim time it arrived); a command older than ``cmd_timeout`` counts as zero, so a robot whose
controller went silent stops. Its outputs are the state at the end of the step and what
happened during it.
"""

from dataclasses import dataclass, field
from typing import Optional

from mp_msgs_py.config import param, StageConfig
from mp_msgs_py.domain import Capture, Collision, Detection, TargetState, UnicycleState
from mp_msgs_py.scenario import Scenario
from mp_sim.world import StepEvents, World


@dataclass(frozen=True)
class SimConfig(StageConfig):
    """Parameters of the sim stage (the ``sim`` node's, one to one)."""

    cmd_timeout: float = param(
        0.5, 'A cmd_vel that stopped arriving counts as zero after this long', unit='s',
        low=0.0, high=60.0, read_only=False)
    captures: bool = param(
        True, 'Capture a target that stays near a pursuer (false: a detection-only run, as '
        "the mission benchmark's static strategy: targets cross S to the end)")


@dataclass
class SimInputs:
    """The commands that arrived since the last step."""

    commands: dict[int, tuple[float, float]] = field(default_factory=dict)
    """Pursuer -> its latest (v, w); validated (finite) by the ports."""


@dataclass
class SimOutputs:
    """The world at the end of a step (or at the start) and what happened in the step."""

    t: float
    pursuers: list[UnicycleState]
    targets: list[TargetState]
    detections: list[Detection] = field(default_factory=list)
    entered: list[int] = field(default_factory=list)
    exits: list[TargetState] = field(default_factory=list)
    captures: list[tuple[Capture, TargetState]] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)


class SimStage:
    """Steps a scenario's world; the commands it applies are the latest fresh ones."""

    def __init__(self, scenario: Scenario, config: SimConfig = SimConfig()):
        self.scenario = scenario
        self.config = config
        self.world = World(scenario, captures=config.captures)
        self._cmd: dict[int, tuple[float, float, float]] = {}  # i -> (v, w, sim time taken)

    @property
    def t(self) -> float:
        """The world's time (the start of the next step)."""
        return self.world.t

    @property
    def finished(self) -> bool:
        """True once the scenario's duration has been simulated."""
        return self.world.finished

    def start(self) -> SimOutputs:
        """Return the state at the start of the run (nothing has happened yet)."""
        return self._outputs(StepEvents(self.world.t))

    def step(self, t: float, inputs: Optional[SimInputs] = None) -> SimOutputs:
        """Apply the commands taken up to ``t`` (the world's time) for one step."""
        if abs(t - self.world.t) > 1e-9:
            raise ValueError(f'the sim is at t={self.world.t}, asked to step at t={t}')
        for i, (v, w) in (inputs.commands.items() if inputs is not None else ()):
            self._cmd[i] = (v, w, t)
        n = len(self.scenario.pursuers)
        timeout = self.config.cmd_timeout
        fresh = [self._cmd.get(i, (0.0, 0.0, -float('inf'))) for i in range(n)]
        v = [c[0] if t - c[2] <= timeout else 0.0 for c in fresh]
        w = [c[1] if t - c[2] <= timeout else 0.0 for c in fresh]
        return self._outputs(self.world.step(v, w))

    def _outputs(self, ev: StepEvents) -> SimOutputs:
        return SimOutputs(ev.t, self.world.pursuer_states(), self.world.target_states(),
                          [d.detection for d in ev.detections], list(ev.entered),
                          list(ev.exits), list(ev.captures), list(ev.collisions))
