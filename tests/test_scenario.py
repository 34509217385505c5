"""Scenario loading: the shipped files are valid; each kind of mistake gets one clear error."""

import copy
import math
from pathlib import Path
import subprocess

from conftest import BIN
import pytest
import yaml

from mp_msgs_py.scenario import load_scenario, scenario_path, ScenarioError, shipped_scenarios


@pytest.fixture(scope='module')
def paper_tree() -> dict:
    return yaml.safe_load(scenario_path('paper').read_text())


def write(tmp_path: Path, tree: dict, name: str = 'bad.yaml') -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(tree, sort_keys=False))
    return path


@pytest.mark.parametrize('name', ['paper', 'paper_open'])
def test_shipped_scenarios_load(name):
    sc = load_scenario(name)
    assert len(sc.pursuers) == 5
    assert [p.sensor_radius for p in sc.pursuers] == [1.5, 1.25, 1.0, 1.0, 1.0]
    assert all(p.platform_side == 0.25 for p in sc.pursuers)
    assert (sc.w1, sc.w2, sc.w3, sc.k_coverage) == (5.0, 1.0, 1.0, 2)
    assert len(sc.targets.scripted) == 2
    assert sc.targets.v_max < min(p.v_max for p in sc.pursuers)
    assert name in shipped_scenarios()


def test_default_has_convex_obstacles_and_open_variant_none():
    assert len(load_scenario('paper').obstacles) == 4
    assert load_scenario('paper_open').obstacles == ()


def test_clockwise_boundary_is_stored_counter_clockwise(tmp_path, paper_tree):
    tree = copy.deepcopy(paper_tree)
    tree['workspace']['boundary'] = tree['workspace']['boundary'][::-1]
    sc = load_scenario(str(write(tmp_path, tree, 'cw.yaml')))
    assert sc.workspace.exterior.is_ccw


def _set(tree, path, value):
    node = tree
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()

# (what is changed, new value, field named in the error, words of the reason)
MISTAKES = [
    (('workspace', 'obstacles', 0), [[4, 1], [6, 1], [5, 1.5], [6, 2], [4, 2]],
     'workspace.obstacles[0]', 'not convex'),
    (('workspace', 'obstacles', 1), [[9, 9], [11, 9], [10, 10.5]],
     'workspace.obstacles[1]', 'not inside the workspace'),
    (('workspace', 'boundary'), [[0, 0], [10, 10], [10, 0], [0, 10]],
     'workspace.boundary', 'not a simple polygon'),
    (('workspace', 'boundary'), [[0, 0], [10, 0]], 'workspace.boundary', 'at least 3 points'),
    (('pursuers', 2, 'pose'), [4.5, 1.5, 0.0], 'pursuers[2].pose',
     'collision with workspace.obstacles[0]'),
    (('pursuers', 1, 'pose'), [8.7, 1.6, 0.0], 'pursuers[1].pose',
     'collision with pursuers[0]'),
    (('pursuers', 2, 'pose'), [0.1, 5.0, 0.0], 'pursuers[2].pose', 'not inside the workspace'),
    (('pursuers', 2, 'pose'), [1.0, 2.0], 'pursuers[2].pose', '[x, y, theta]'),
    (('pursuers', 0, 'sensor_radius'), -1.0, 'pursuers[0].sensor_radius', 'must be > 0'),
    (('pursuers', 0, 'platform_side'), 0.0, 'pursuers[0].platform_side', 'must be > 0'),
    (('pursuers', 3, 'v_max'), 'fast', 'pursuers[3].v_max', 'must be a number'),
    (('pursuers', 3, 'w_max'), True, 'pursuers[3].w_max', 'must be a number'),
    (('pursuers', 0, 'sensor_radious'), 1.5, 'pursuers[0].sensor_radious',
     "did you mean 'sensor_radius'"),
    (('pursuers', 0, 'sensor_radius'), _DELETE, 'pursuers[0].sensor_radius',
     'missing required key'),
    (('targets', 'v_max'), 0.5, 'targets.v_max', 'must be below'),
    (('targets', 'v_max'), 0.7, 'targets.v_max', 'must be below'),
    (('targets', 'v_min'), 0.0, 'targets.v_min', 'must be in'),
    (('targets', 'scripted', 0, 'entry'), [3.0, 3.0], 'targets.scripted[0].entry',
     'not on the workspace boundary'),
    (('targets', 'scripted', 0, 'heading'), -math.pi / 2, 'targets.scripted[0].heading',
     'does not point into'),
    (('targets', 'scripted', 1, 'speed'), 0.4, 'targets.scripted[1].speed', 'must be in'),
    (('sensing', 'p_detect'), 1.5, 'sensing.p_detect', 'in (0, 1]'),
    (('sensing', 'noise_sigma'), -0.1, 'sensing.noise_sigma', '>= 0'),
    (('sensing', 'rate'), 7.0, 'simulation.step', 'must divide the sensor period'),
    (('tracking', 'k_confirm'), 2.5, 'tracking.k_confirm', 'must be an integer'),
    (('tracking', 'k_confirm'), 0, 'tracking.k_confirm', 'must be >= 1'),
    (('coverage', 'k'), 6, 'coverage.k', 'number of pursuers'),
    (('capture', 'threshold'), -0.25, 'capture.threshold', 'must be > 0'),
    (('rewards', 'w4'), 1.0, 'rewards.w4', 'unknown key'),
    (('simulation',), _DELETE, 'simulation', 'missing required key'),
    (('simulation', 'duration'), float('inf'), 'simulation.duration', 'must be finite'),
    (('pursuers',), [], 'pursuers', 'at least 1'),
    (('pursuers',), {'a': 1}, 'pursuers', 'must be a list'),
]


@pytest.mark.parametrize('path,value,field,reason', MISTAKES,
                         ids=[f'{m[2]}:{m[3]}' for m in MISTAKES])
def test_each_mistake_gets_a_clear_error(tmp_path, paper_tree, path, value, field, reason):
    tree = copy.deepcopy(paper_tree)
    _set(tree, path, value)
    bad = write(tmp_path, tree)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(bad))
    exc = info.value
    assert exc.field == field
    assert reason in exc.reason
    assert exc.source == str(bad)
    message = str(exc)
    assert message.startswith(f'{bad}:') and field in message and reason in message


def test_error_names_the_line(tmp_path):
    text = scenario_path('paper').read_text().replace('sensor_radius: 1.25', 'sensor_radius: -2')
    bad = tmp_path / 'line.yaml'
    bad.write_text(text)
    line = 1 + next(i for i, row in enumerate(text.splitlines()) if 'sensor_radius: -2' in row)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(bad))
    assert info.value.line == line
    assert str(info.value).startswith(f'{bad}:{line}: pursuers[1].sensor_radius: must be > 0')


@pytest.mark.parametrize('text,reason', [
    ('name: x\nname: y\n', 'duplicate key'),
    ('workspace: [1, 2\n', 'invalid YAML'),
    ('- 1\n- 2\n', 'must be a mapping'),
    ('', 'must be a mapping'),
])
def test_unreadable_files(tmp_path, text, reason):
    bad = tmp_path / 'broken.yaml'
    bad.write_text(text)
    with pytest.raises(ScenarioError, match=reason):
        load_scenario(str(bad))


def test_missing_file_lists_shipped_scenarios():
    with pytest.raises(ScenarioError, match='no such file.*paper'):
        load_scenario('no_such_scenario')


@pytest.mark.parametrize('tool', ['check_scenario', 'marco_polo'])
def test_command_line_exits_2_without_traceback(tmp_path, paper_tree, tool):
    tree = copy.deepcopy(paper_tree)
    tree['pursuers'][0]['sensor_radius'] = -1.0
    bad = write(tmp_path, tree)
    args = [str(bad)] if tool == 'check_scenario' else ['--scenario', str(bad), '--output',
                                                         str(tmp_path / 'out')]
    proc = subprocess.run([str(BIN / tool), *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    assert f'{bad}:' in proc.stderr and 'pursuers[0].sensor_radius: must be > 0' in proc.stderr
    assert not (tmp_path / 'out').exists()


def test_check_scenario_accepts_shipped():
    proc = subprocess.run([str(BIN / 'check_scenario'), 'paper', 'paper_open'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count(': ok: ') == 2
