"""Stage configs: one definition per parameter, the same for nodes, launcher and runner."""

from dataclasses import dataclass, fields
import math
from pathlib import Path
import subprocess
import sys

from conftest import BIN, ROOT
from hypothesis import given, strategies as st
import pytest

from mp_bringup.launcher import node_parameters, node_specs
from mp_bringup.runner import STAGE_CONFIGS, stage_configs, StageConfigs
from mp_msgs_py.config import (
    changed,
    ConfigError,
    from_parameters,
    param,
    params_of,
    StageConfig,
)
from mp_msgs_py.scenario import load_scenario


@dataclass(frozen=True)
class Example(StageConfig):
    rate: float = param(10.0, 'A rate', unit='Hz', low=0.1, high=100.0)
    count: int = param(3, 'A count', low=0, high=5)
    flag: bool = param(False, 'A flag')
    law: str = param('a', 'A choice', choices=('a', 'b'))


def test_defaults_and_metadata():
    c = Example()
    assert (c.rate, c.count, c.flag, c.law) == (10.0, 3, False, 'a')
    names = [n for n, _, _, _ in params_of(Example)]
    assert names == ['rate', 'count', 'flag', 'law']
    assert changed(c) == {}
    assert changed(Example(count=4)) == {'count': 4}


@pytest.mark.parametrize('kwargs,message', [
    ({'rate': 0.0}, 'rate: 0.0 is out of range [0.1, 100] Hz'),
    ({'rate': math.nan}, 'rate: must be finite'),
    ({'rate': 'fast'}, 'rate: must be float'),
    ({'count': 6}, 'count: 6 is out of range [0, 5]'),
    ({'count': True}, 'count: must be int'),
    ({'count': 2.5}, 'count: must be int'),
    ({'flag': 1}, 'flag: must be bool'),
    ({'law': 'c'}, 'law: must be one of a, b'),
])
def test_bad_values_are_refused_with_the_parameter_named(kwargs, message):
    with pytest.raises(ConfigError, match=message.replace('[', r'\[').replace(']', r'\]')):
        Example(**kwargs)


def test_ints_become_floats_and_whole_floats_ints():
    c = from_parameters(Example, {'rate': 2, 'count': 4.0})
    assert c.rate == 2.0 and isinstance(c.rate, float)
    assert c.count == 4 and isinstance(c.count, int)


def test_an_unknown_name_says_the_nearest():
    with pytest.raises(ConfigError, match="unknown \\(did you mean 'rate'\\?\\)"):
        from_parameters(Example, {'rat': 1.0})


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_range_rule_is_exactly_the_interval(x):
    ok = 0.1 <= x <= 100.0
    try:
        Example(rate=x)
    except ConfigError:
        assert not ok
    else:
        assert ok


@pytest.mark.parametrize('cls', list(STAGE_CONFIGS.values()))
def test_every_stage_parameter_has_a_description_and_a_valid_default(cls):
    cls()  # the defaults pass their own rules
    for f in fields(cls):
        assert 'param' in f.metadata, f'{cls.__name__}.{f.name} is not a parameter'
        meta = f.metadata['param']
        assert len(meta.description) > 10, f.name
        if isinstance(f.default, (int, float)) and not isinstance(f.default, bool):
            assert meta.low is not None and meta.high is not None, f'{f.name} has no range'


def test_launcher_parameters_reach_nodes_and_runner_alike():
    params = node_parameters(['tracker.k_confirm=2', 'planner.replan_rate=2',
                              'pursuit.handover=0.4', 'sim.real_time_factor=3',
                              'sim.cmd_timeout=1'])
    assert params == {'tracker': {'k_confirm': 2}, 'planner': {'replan_rate': 2.0},
                      'pursuit': {'handover': 0.4},
                      'sim': {'real_time_factor': 3.0, 'cmd_timeout': 1.0}}
    configs = stage_configs(params)
    assert configs.tracker.k_confirm == 2 and configs.planner.replan_rate == 2.0
    assert configs.pursuit.handover == 0.4 and configs.sim.cmd_timeout == 1.0
    # Everything else is the dataclasses' default: the one definition.
    assert changed(configs.planner) == {'replan_rate': 2.0}
    specs = {s.name: s for s in node_specs(load_scenario('paper'), 'paper', None, True,
                                           params=params)}
    assert specs['tracker'].params['k_confirm'] == 2
    assert specs['planner'].params['replan_rate'] == 2.0
    assert all(specs[f'pursuit_{i}'].params['handover'] == 0.4 for i in range(5))
    assert specs['sim'].params['real_time_factor'] == 3.0
    # No stage default is restated by the launcher.
    for spec in specs.values():
        cls = STAGE_CONFIGS.get(spec.name.split('_')[0])
        if cls is not None:
            mine = {k for k in spec.params if k in cls.__dataclass_fields__}
            assert mine <= set(params.get(spec.name.split('_')[0], {})), (spec.name, mine)


@pytest.mark.parametrize('assignment,message', [
    ('tracker.k_confirm=-1', 'tracker.k_confirm: -1 is out of range'),
    ('tracker.k_confrim=2', "did you mean 'k_confirm'"),
    ('planner.replan_rate=fast', 'planner.replan_rate: must be float'),
    ('radar.range=2', "no node 'radar'"),
    ('k_confirm=2', 'expected NODE.NAME=VALUE'),
    # The run's own wiring: a sim that never ends, one stage free-running.
    ('sim.exit_at_end=false', 'sim.exit_at_end: set by the launcher: the run ends when'),
    ('sim.lockstep=false', 'sim.lockstep: set by the launcher: lockstep unless --no-lockstep'),
    ('tracker.lockstep=false', 'tracker.lockstep: set by the launcher'),
    # Unknown: every name -p takes for the node is listed, its node's own too.
    ('sim.nonexistent=1', r'sim.nonexistent: unknown; known: cmd_timeout, captures, '
     r'real_time_factor, lockstep_timeout, start_timeout, marker_rate$'),
    # As rcl reads them: floats, not finite.
    ('sim.cmd_timeout=nan', 'sim.cmd_timeout: must be finite, got nan'),
    ('tracker.arrival_settle=-inf', 'tracker.arrival_settle: must be finite, got -inf'),
    ('sim.cmd_timeout=nan2', "sim.cmd_timeout: must be float, got 'nan2'"),
])
def test_bad_launcher_parameters(assignment, message):
    with pytest.raises(ConfigError, match=message):
        node_parameters([assignment])


def test_the_parameters_refused_as_wired_are_those_the_launcher_sets():
    from mp_bringup.launcher import WIRED
    from mp_sim.sim_node import SimNodeConfig
    from mp_tracker.tracker_node import TrackerNodeConfig
    specs = {s.name: s for s in node_specs(load_scenario('paper'), 'paper', Path('bag'), True,
                                           status_file=Path('status.json'))}
    for node, cls in (('sim', SimNodeConfig), ('tracker', TrackerNodeConfig)):
        node_own = set(cls.__dataclass_fields__) | {'lockstep'}
        assert set(WIRED[node]) == set(specs[node].params) & node_own, node


def test_marco_polo_rejects_a_bad_parameter_in_one_line(tmp_path):
    proc = subprocess.run([str(BIN / 'marco_polo'), '--in-process', '--output',
                           str(tmp_path / 'o'), '-p', 'planner.replan_rate=0'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0, proc.stderr
    assert 'planner.replan_rate' in proc.stderr and 'out of range' in proc.stderr


def test_default_stage_configs_are_the_dataclass_defaults():
    assert stage_configs({}) == StageConfigs()


@pytest.mark.ros
def test_a_node_declares_its_stage_parameters(ros_context):
    from rclpy.parameter import Parameter

    from mp_planner.planner_node import PlannerNode
    from mp_planner.stage import PlannerConfig
    node = PlannerNode(context=ros_context, parameter_overrides=[
        Parameter('replan_rate', value=2.0)])
    try:
        assert node.ports.stage.config == PlannerConfig(replan_rate=2.0)
        d = node.describe_parameter('replan_rate')
        assert d.read_only and d.floating_point_range[0].from_value == 0.01
        assert '[Hz]' in d.description and d.additional_constraints == ''
        # A choice's options are its constraints, as `ros2 param describe` shows them.
        choices = {f.name: f.metadata['param'].choices for f in fields(PlannerConfig)
                   if f.metadata['param'].choices}
        assert choices['strategy'][0] == ''  # the scenario's
        for name, options in choices.items():
            got = node.describe_parameter(name).additional_constraints
            assert got == 'one of: ' + ', '.join(repr(o) if o == '' else o for o in options)
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_writable_parameter_is_checked_by_the_dataclass_rule(ros_context):
    from rclpy.parameter import Parameter

    from mp_pursuit.pursuit_node import PursuitNode
    node = PursuitNode(context=ros_context, namespace='pursuer_0')
    try:
        ok = node.set_parameters([Parameter('waypoint_tolerance', value=0.2)])[0]
        assert ok.successful and node.pursuer.config.waypoint_tolerance == 0.2
        bad = node.set_parameters([Parameter('waypoint_tolerance', value=9.0)])[0]
        assert not bad.successful and node.pursuer.config.waypoint_tolerance == 0.2
        # A rule of the node's own (handover within 4 turn radii: 2 m here) refuses too.
        far = node.set_parameters([Parameter('handover', value=4.5)])[0]
        assert not far.successful and 'turn radii' in far.reason
        assert node.pursuer.config.handover == 0.5
    finally:
        node.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize('start', [True, False])
@pytest.mark.parametrize('node', ['tracker', 'planner', 'pursuit', 'fault_relay'])
def test_a_running_node_keeps_its_clock(ros_context, node, start):
    """use_sim_time stays what the node started with: a switch would jump its times."""
    from rclpy.parameter import Parameter

    from mp_bringup.fault_relay_node import FaultRelay
    from mp_msgs_py.nodes import CLOCK_FIXED
    from mp_planner.planner_node import PlannerNode
    from mp_pursuit.pursuit_node import PursuitNode
    from mp_tracker.tracker_node import TrackerNode
    clock = [Parameter('use_sim_time', value=start)]
    made = {'tracker': lambda: TrackerNode(context=ros_context, parameter_overrides=clock),
            'planner': lambda: PlannerNode(context=ros_context, parameter_overrides=clock),
            'pursuit': lambda: PursuitNode(context=ros_context, namespace='pursuer_0',
                                           parameter_overrides=clock),
            'fault_relay': lambda: FaultRelay(context=ros_context, parameter_overrides=[
                *clock, Parameter('input', value='a'), Parameter('output', value='b')])}[node]()
    try:
        switched = made.set_parameters([Parameter('use_sim_time', value=not start)])[0]
        assert not switched.successful and switched.reason == CLOCK_FIXED
        assert made.get_parameter('use_sim_time').value is start
        assert made.get_clock().ros_time_is_active is start
        assert made.set_parameters([Parameter('use_sim_time', value=start)])[0].successful
    finally:
        made.destroy_node()


@pytest.mark.ros
def test_an_atomic_change_another_callback_refuses_changes_nothing(ros_context):
    """A config takes a change only once the whole set is made (ros2 param load, atomic)."""
    from rclpy.parameter import Parameter

    from mp_bringup.fault_relay_node import FaultRelay
    from mp_pursuit.pursuit_node import PursuitNode
    relay = FaultRelay(context=ros_context, parameter_overrides=[
        Parameter('input', value='a'), Parameter('output', value='b')])
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0')
    try:
        # keep_clock refuses the clock: the drop that came with it is not taken either.
        refused = relay.set_parameters_atomically([Parameter('drop', value=1.0),
                                                   Parameter('use_sim_time', value=True)])
        assert not refused.successful
        assert relay.get_parameter('drop').value == 0.0 and relay.model.config.drop == 0.0
        assert relay.set_parameters_atomically([Parameter('drop', value=1.0)]).successful
        assert relay.model.config.drop == 1.0
        # The pursuit's own rule refuses the handover: the tolerance with it stays as it was.
        before = pursuit.pursuer.config
        refused = pursuit.set_parameters_atomically([
            Parameter('waypoint_tolerance', value=0.2), Parameter('handover', value=4.5)])
        assert not refused.successful and 'turn radii' in refused.reason
        assert pursuit.pursuer.config == before
        assert pursuit.get_parameter('waypoint_tolerance').value == before.waypoint_tolerance
        # A later change starts from the parameters as they are, not from the refused set.
        assert pursuit.set_parameters([Parameter('handover', value=0.6)])[0].successful
        assert pursuit.pursuer.config.waypoint_tolerance == before.waypoint_tolerance
        assert pursuit.pursuer.config.handover == 0.6
    finally:
        relay.destroy_node()
        pursuit.destroy_node()


def test_the_readme_parameter_tables_are_the_nodes_own(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'mp_bringup.parameter_table', '--check',
                           str(ROOT / 'README.md')], capture_output=True, text=True,
                          timeout=120, env=_env(tmp_path))
    assert proc.returncode == 0, proc.stderr[-2000:]


def _env(tmp_path):
    import os
    return {**os.environ, 'ROS_LOG_DIR': str(tmp_path / 'log')}
