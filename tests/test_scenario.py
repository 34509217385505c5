"""Scenario loading: the shipped files are valid; each kind of mistake gets one clear error."""

import copy
import math
import os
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
    (('pursuers', 1, 'pose'), [7.3, 4.2, 0.0], 'pursuers[1].pose',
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


@pytest.mark.parametrize('special', ['fifo', '/dev/null', '/dev/tty'])
def test_what_is_not_a_regular_file_is_refused_not_waited_on(tmp_path, special):
    """Opening a FIFO blocks until a writer comes, reading a terminal until a line comes."""
    path = tmp_path / 'fifo.yaml' if special == 'fifo' else Path(special)
    if special == 'fifo':
        os.mkfifo(path)
    elif not path.exists():
        pytest.skip(f'no {special} here')
    with pytest.raises(ScenarioError, match='is not a regular file'):
        load_scenario(str(path))


def test_a_bare_name_of_a_file_here_says_how_to_give_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / '2024').write_text('name: x\n')
    with pytest.raises(ScenarioError, match=r'no such file.*give \./2024'):
        load_scenario('2024')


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


# --- Bad input found by fuzzing: each a clear one-line error, or normalised -----------------

def test_a_closed_ring_loses_its_repeat_and_runs_like_the_open_one(tmp_path, paper_tree):
    tree = copy.deepcopy(paper_tree)
    ring = tree['workspace']['boundary'] + [tree['workspace']['boundary'][0]]
    tree['workspace']['boundary'] = ring
    tree['workspace']['obstacles'][0] = tree['workspace']['obstacles'][0] + [
        tree['workspace']['obstacles'][0][0]]
    sc = load_scenario(str(write(tmp_path, tree, 'ring.yaml')))
    paper = load_scenario('paper')
    assert sc.boundary == paper.boundary and sc.obstacles == paper.obstacles


def test_a_clockwise_obstacle_is_stored_counter_clockwise(tmp_path, paper_tree):
    tree = copy.deepcopy(paper_tree)
    tree['workspace']['obstacles'][1] = tree['workspace']['obstacles'][1][::-1]
    sc = load_scenario(str(write(tmp_path, tree, 'cw.yaml')))
    assert sc.obstacle_polygons()[1].exterior.is_ccw
    assert set(sc.obstacles[1]) == set(load_scenario('paper').obstacles[1])


# (what is changed, new value, field named, words of the reason)
FOUND = [
    (('workspace', 'boundary'), [[0, 0], [10, 0], [10, 0], [10, 10], [0, 10]],
     'workspace.boundary[2]', 'repeats workspace.boundary[1]'),
    (('workspace', 'boundary'), [[0, 0], [10, 0], [10, 10], [10, 10.0001], [0, 10]],
     'workspace.boundary[3]', 'shorter than 0.001 m'),
    (('workspace', 'obstacles', 1), [[1.0, 4.5], [1.0, 4.5], [2.2, 4.5], [1.6, 5.6]],
     'workspace.obstacles[1][1]', 'repeats'),
    (('workspace', 'boundary'), [[0, 0], [1e5, 0], [0, 10]], 'workspace.boundary[1]',
     'x must be finite and in [-10000, 10000] m'),
    (('sensing', 'clutter_rate'), 1e6, 'sensing.clutter_rate', 'must be in [0, 10] 1/s'),
    (('simulation', 'duration'), 1e308, 'simulation.duration', 'must be in (0, 86400] s'),
    (('simulation', 'step'), 1e-9, 'simulation.step', 'must be in [0.001, 1] s'),
    (('simulation', 'duration'), 86400.0, 'simulation.duration', 'at most 1000000 steps'),
    (('targets', 'random'), {'rate': 1e6, 'max_count': 5, 'seed': 1}, 'targets.random.rate',
     'must be in (0, 10] 1/s'),
    (('targets', 'random'), {'rate': 1.0, 'max_count': 10**9, 'seed': 1},
     'targets.random.max_count', 'must be <= 10000'),
    (('pursuers', 0, 'sensor_radius'), 1e308, 'pursuers[0].sensor_radius',
     'must be in [0.01, 1000] m'),
    (('pursuers', 0, 'v_max'), 1e308, 'pursuers[0].v_max', 'must be in [0.001, 100] m/s'),
    (('pursuers', 0, 'w_max'), 1e-300, 'pursuers[0].w_max', 'must be in [0.01, 100] rad/s'),
    (('pursuers', 0, 'pose'), [7.154, 4.253, 1e308], 'pursuers[0].pose',
     'theta must be finite and in [-100, 100] rad'),
    (('targets', 'v_max'), 1e308, 'targets.v_max', 'must be in (0, 100] m/s'),
    (('rewards', 'w2'), 1e308, 'rewards.w2', 'must be in [0, 1000000]'),
    (('sensing', 'noise_sigma'), 1e308, 'sensing.noise_sigma', 'must be in [0, 10] m'),
    (('capture', 'threshold'), 1e308, 'capture.threshold', 'must be in [0.001, 100] m'),
    (('targets', 'scripted', 0, 't_enter'), 1e308, 'targets.scripted[0].t_enter',
     'must be in [0, 86400] s'),
    (('simulation', 'seed'), 10**25, 'simulation.seed', 'must be <= 9223372036854775807'),
    (('simulation', 'seed'), 2.0, 'simulation.seed', 'must be an integer'),
    (('rewards', 'w1'), 10**25, 'rewards.w1', 'must be in [0, 1000000], got an integer of 26'),
    (('name',), '../../escaped_by_name', 'name', "must be 1 to 64 letters, digits, '_'"),
    (('name',), 'a\x00b\x07c', 'name', r"got 'a\x00b\x07c'"),
    (('name',), 'x' * 65, 'name', 'must be 1 to 64'),
    (('pursuers', 0, 'name'), 'robot one', 'pursuers[0].name', 'must be 1 to 64'),
]


@pytest.mark.parametrize('path,value,field,reason', FOUND, ids=[f'{m[2]}:{m[3]}' for m in FOUND])
def test_found_by_fuzzing_is_a_clear_error(tmp_path, paper_tree, path, value, field, reason):
    test_each_mistake_gets_a_clear_error(tmp_path, paper_tree, path, value, field, reason)


def _text_error(tmp_path: Path, text: str) -> ScenarioError:
    bad = tmp_path / 'text.yaml'
    bad.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(bad))
    message = str(info.value)
    assert '\n' not in message and len(message) <= 300
    return info.value


PAPER_TEXT = scenario_path('paper').read_text()


@pytest.mark.parametrize('text,reason', [
    (PAPER_TEXT.replace('seed: 1}', 'seed: ' + '9' * 400 + '}'),
     'invalid YAML: an integer of 400 digits'),
    (PAPER_TEXT + '? [a, b]\n: 1\n', 'a key must be a plain name, not a list'),
    (PAPER_TEXT.replace('w1: 5.0', 'w1: ' + '[' * 600 + ']' * 600),
     'nested deeper than 20 levels'),
    ('a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [' + ', '.join([f'*{chr(97 + i)}'] * 9) + ']\n'
        for i in range(8)), 'more than 20000 values once its aliases are expanded'),
    (PAPER_TEXT + 'x: &r [*r]\n', 'recursive structure'),
    (PAPER_TEXT.replace('name: paper_section_v', 'name: "' + 'x' * 10_000_000 + '"'),
     'larger than 64 KiB'),
    (PAPER_TEXT.replace('name: paper_section_v', 'name: a\x07b'),
     'unacceptable character #x0007'),
])
def test_hostile_yaml_is_refused_before_it_is_built(tmp_path, text, reason):
    assert reason in str(_text_error(tmp_path, text))


def test_an_alias_bomb_in_a_value_gives_a_short_message(tmp_path):
    # Three levels of ten (2346 values once expanded): the message shows a few of them.
    levels = ['&a0 ["lol"]'] + [f'&a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']'
                                for i in range(1, 4)]
    text = PAPER_TEXT.replace('w1: 5.0', 'w1: [' + ', '.join(levels) + ']')
    exc = _text_error(tmp_path, text)
    assert exc.field == 'rewards.w1' and 'must be a number, got a list' in exc.reason
    assert len(str(exc)) < 120


def test_the_readme_has_the_bounds_table():
    from mp_msgs_py.scenario import bounds_table
    readme = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    assert bounds_table() in readme


def test_the_default_output_folder_stays_inside_output(tmp_path):
    from mp_bringup.launcher import default_output
    root = tmp_path / 'output'
    root.mkdir()
    assert default_output('paper_section_v', root) == root / 'paper_section_v'
    (root / 'link').symlink_to(tmp_path)
    for name in ('../../escaped_by_name', '..', '', '/etc', 'a/b', 'link'):
        with pytest.raises(OSError, match='inside'):
            default_output(name, root)
