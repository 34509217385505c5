"""The deterministic in-process runner: the stages of a run stepped in one process.

No DDS, no timers, and no stage logic here: each step goes through the same stages' ports
(:mod:`mp_msgs_py.ports`) in the order of the nodes' lockstep chain (sim -> tracker ->
planner -> pursuits -> sim). What a stage publishes is delivered, as the same message
objects its node would publish, to every stage that subscribes to that topic, and kept as a
recorder would (a time through nanoseconds, a heading through a quaternion), so a node run
in lockstep and this run are the same run. The stages take the same parameter overrides as
the nodes (:func:`stage_configs`).
"""

from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass, field
import gc
import threading
import time
from typing import Any, Callable, Mapping, Optional

from mp_bringup.faults import FaultyLink
from mp_bringup.run_data import run_from_messages, RunData
from mp_msgs_py import conversions as cv
from mp_msgs_py.config import ConfigError, from_parameters
from mp_msgs_py.ports import Outbox
from mp_msgs_py.scenario import Scenario
from mp_planner.ports import PlannerPorts
from mp_planner.stage import PlannerConfig
from mp_pursuit.ports import PursuitPorts
from mp_pursuit.pursuer import PursuitConfig
from mp_sim.ports import SimPorts
from mp_sim.stage import SimConfig
from mp_tracker.ports import TrackerPorts
from mp_tracker.stage import TrackerStageConfig

STAGE_CONFIGS = {'sim': SimConfig, 'tracker': TrackerStageConfig, 'planner': PlannerConfig,
                 'pursuit': PursuitConfig}
"""Each node's stage config, by node name (every pursuit node takes ``pursuit``'s)."""


@dataclass(frozen=True)
class StageConfigs:
    """The configs of every stage of a run."""

    sim: SimConfig = field(default_factory=SimConfig)
    tracker: TrackerStageConfig = field(default_factory=TrackerStageConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    pursuit: PursuitConfig = field(default_factory=PursuitConfig)


def stage_configs(overrides: Optional[Mapping[str, Mapping[str, Any]]] = None) -> StageConfigs:
    """Return the stages' configs with ``overrides`` (node name -> {parameter: value}).

    Parameters that are not a stage's (a node's transport settings such as ``lockstep``)
    are the launcher's business and are ignored here.

    Raises:
        ConfigError: for an unknown node, or a stage parameter with a bad value.

    """
    out = {}
    for node, values in (overrides or {}).items():
        if node not in STAGE_CONFIGS:
            raise ConfigError(f'{node}.*', f'no node {node!r} (nodes: '
                              f'{", ".join(STAGE_CONFIGS)})')
        cls = STAGE_CONFIGS[node]
        mine = {k: v for k, v in values.items() if k in cls.__dataclass_fields__}
        try:
            out[node] = from_parameters(cls, mine)
        except ConfigError as exc:
            raise ConfigError(f'{node}.{exc.name}', exc.reason) from None
    return StageConfigs(**out)


class Bus:
    """Delivers what a stage publishes to the stages that subscribe, and keeps it all."""

    def __init__(self, stages: list[Any], link: Optional[FaultyLink] = None,
                 keep: Optional[Callable[[str], bool]] = None):
        # Each subscriber's bound take, by topic: a 20-pursuer step delivers some 60
        # messages, so neither the method nor a topic's absolute name is looked up anew.
        self._readers: dict[str, list[Callable[[str, Any], None]]] = defaultdict(list)
        for stage in stages:
            for topic in stage.subscriptions:
                self._readers[topic.name].append(stage.take)
        self._absolute: dict[str, str] = {}
        self.wire: list[tuple[str, int, Any]] = []
        """``(absolute topic, sim time in ns, message)``: what a recorder would write."""
        self.link = link
        """Decides what is delivered when (message faults); the wire keeps what was sent."""
        self.keep = keep
        """Which topics the wire keeps (all if None): a long run need not keep its odometry."""

    def publish(self, t: float, box: Outbox) -> None:
        """Deliver every message of ``box`` published at ``t`` (and the link's now due)."""
        stamp = cv.nanoseconds(t)
        keep, link, readers, absolute = self.keep, self.link, self._readers, self._absolute
        wire = self.wire
        for topic, msg in box:
            if keep is None or keep(topic):
                name = absolute.get(topic)
                if name is None:
                    name = absolute[topic] = topic if topic.startswith('/') else f'/{topic}'
                wire.append((name, stamp, msg))
            if link is not None:
                link.send(t, topic, msg)
                continue
            for take in readers.get(topic, ()):
                take(topic, msg)
        if link is not None:
            for topic, msg in link.due(t):
                for take in readers.get(topic, ()):
                    take(topic, msg)


GC_THRESHOLD = 1_000_000
"""Allocations between the collections of the youngest generation during a run (net of
those freed): a default run, or a 20 x 50 team's, makes no collection at all."""

_COLLECTOR_LOCK = threading.Lock()
_COLLECTOR = {'runs': 0, 'before': None}
"""Runs under way in this process (threads: a Dask worker's), the thresholds before the
first: the last one to end restores them."""


@contextmanager
def _collector_idle():
    """Raise the youngest generation's threshold to :data:`GC_THRESHOLD` while runs last."""
    with _COLLECTOR_LOCK:
        if not _COLLECTOR['runs']:
            before = _COLLECTOR['before'] = gc.get_threshold()
            gc.set_threshold(max(before[0], GC_THRESHOLD), *before[1:])
        _COLLECTOR['runs'] += 1
    try:
        yield
    finally:
        with _COLLECTOR_LOCK:
            _COLLECTOR['runs'] -= 1
            if not _COLLECTOR['runs']:
                gc.set_threshold(*_COLLECTOR['before'])


StageHook = Callable[[str, Any, float, float, Outbox], None]
"""``(stage name, its ports, t, wall seconds, what it published)``, after each step."""


def run_in_process(scenario: Scenario, configs: StageConfigs = StageConfigs(),
                   on_step: Optional[Callable[[float], None]] = None,
                   on_stage: Optional[StageHook] = None,
                   link: Optional[FaultyLink] = None,
                   keep: Optional[Callable[[str], bool]] = None,
                   deferred: bool = True) -> RunData:
    """Run ``scenario`` to its end and return what a recorder would have seen.

    ``on_step(t)`` is called after every step (a progress bar), ``on_stage`` after every
    stage's step (``sim``, ``tracker``, ``planner``, ``pursuit_<i>``: a benchmark's timer).
    ``link`` faults the messages (:mod:`mp_bringup.faults`), ``keep(topic)`` picks what is
    recorded (:class:`Bus`). ``deferred`` (the default) passes
    :class:`mp_msgs_py.conversions.Deferred` messages: the same values as rclpy messages
    (which ``deferred=False`` passes, as the nodes do), built only if read as messages.
    """
    # A run makes its objects (messages, states, track estimates) in no reference cycles:
    # runs of the shipped scenarios and of a 20 x 50 team, the collector off, leave nothing
    # for a collection to find. What a collection does is traverse what the run keeps (the
    # wire) and what a step makes: at 20 000 allocations a default run made 15 collections
    # (0.10-0.19 s of 1.1-1.2 s), and without them it is 1.12x faster. Only as a backstop
    # then, and as before afterwards (the last of concurrent runs restores it): when garbage
    # is collected changes no value the stages compute (none reads an address or depends on
    # a finalizer's timing; the hypothesiser's id-keyed cache checks its weak reference).
    # The threshold is the process's: threads that run runs back to back (a Dask worker's)
    # keep it raised for the rest of that process's code too, until the last run ends.
    with _collector_idle():
        return _run(scenario, configs, on_step, on_stage, link, keep, deferred)


def _run(scenario: Scenario, configs: StageConfigs, on_step: Optional[Callable[[float], None]],
         on_stage: Optional[StageHook], link: Optional[FaultyLink],
         keep: Optional[Callable[[str], bool]], deferred: bool) -> RunData:
    sim = SimPorts(scenario, configs.sim, deferred=deferred)
    tracker = TrackerPorts(scenario, configs.tracker, deferred=deferred)
    planner = PlannerPorts(scenario, configs.planner, deferred=deferred)
    pursuits = [PursuitPorts(scenario, i, configs.pursuit, deferred=deferred)
                for i in range(len(scenario.pursuers))]
    # The lockstep chain's order after the sim.
    chain = [('tracker', tracker), ('planner', planner),
             *((f'pursuit_{i}', p) for i, p in enumerate(pursuits))]
    bus = Bus([sim, *(ports for _, ports in chain)], link, keep)
    bus.publish(0.0, planner.initial())
    box = sim.start()
    clock = time.perf_counter
    while True:
        t = cv.wire_time(sim.stage.t)
        bus.publish(t, box)
        for name, ports in chain:
            start = clock()
            out = ports.step(t)
            if on_stage is not None:
                on_stage(name, ports, t, clock() - start, out)
            bus.publish(t, out)
        if on_step is not None:
            on_step(t)
        if sim.stage.finished:
            break
        start = clock()
        box = sim.step(sim.stage.t)
        if on_stage is not None:
            on_stage('sim', sim, t, clock() - start, box)
    return run_from_messages(bus.wire)
