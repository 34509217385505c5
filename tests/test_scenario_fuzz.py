"""Fuzzing the scenario loader: over a thousand broken files, each one line and exit 2.

Every file is a mutation of the shipped ``paper.yaml`` that breaks it by construction (a
number out of any sensible range or of the wrong type, deep nesting, an alias bomb, a
recursive alias, a complex or unknown key, a missing required key, control characters in
the name, huge integers, YAML tags). ``check_scenario`` (called in-process, for speed) must
answer each with exactly one line on stderr, ``error: <file>...``, printable and short, and
exit code 2: never a traceback, never more than the time of the test's deadline, never more
than 100 MB of Python allocations (tracemalloc). Random byte noise in the file may leave it
valid: then one ``ok`` line and exit 0. A handful go through the real executable.
"""

import contextlib
import copy
import io
import json
import os
from pathlib import Path
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
import unicodedata

from conftest import BIN
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
import yaml

from mp_msgs_py import check_scenario
from mp_msgs_py.scenario import scenario_path

PAPER_TEXT = scenario_path('paper').read_text()
PAPER = yaml.safe_load(PAPER_TEXT)
PEAK_LIMIT = 100e6
"""Bytes of Python allocations one check may make at most."""
MESSAGE_LIMIT = 400
"""Characters of the one error line at most (``error: `` and the loader's 300)."""
OPTIONAL = {('workspace', 'obstacles'), ('targets', 'scripted'), ('strategy',)}
"""Keys of paper.yaml that may go (the README: everything else is required)."""
KNOWN_KEYS = {'name', 'strategy', 'workspace', 'boundary', 'obstacles', 'pursuers', 'pose',
              'platform_side', 'sensor_radius', 'v_max', 'w_max', 'targets', 'v_min',
              'scripted', 'random', 't_enter', 'entry', 'heading', 'speed', 'rate',
              'max_count', 'seed', 't_start', 't_end', 'sensing', 'noise_sigma', 'p_detect',
              'clutter_rate', 'tracking', 'k_confirm', 'coverage', 'k', 'capture', 'threshold',
              'timeframe', 'rewards', 'w1', 'w2', 'w3', 'simulation', 'duration', 'step'}


def _paths(node, prefix=()):
    """Yield (path, value) of every node of the tree."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


ALL = list(_paths(PAPER))
NUMBERS = [p for p, v in ALL if isinstance(v, (int, float)) and not isinstance(v, bool)]
POINTS = [p for p, v in ALL if isinstance(v, list) and v and all(
    isinstance(c, (int, float)) for c in v)]
MAPPINGS = [p for p, v in ALL if isinstance(v, dict)]
REQUIRED = [p for p, v in ALL if p and isinstance(p[-1], str) and p not in OPTIONAL]
assert len(NUMBERS) > 50 and len(POINTS) > 20 and len(REQUIRED) > 40


def _by_field(paths: list) -> list[list]:
    """Return ``paths`` grouped by field (list indices as one), so each field is as likely."""
    groups: dict = {}
    for path in paths:
        groups.setdefault(tuple('*' if isinstance(k, int) else k for k in path), []).append(path)
    return list(groups.values())


def _one_of(groups: list[list]):
    return st.sampled_from(groups).flatmap(st.sampled_from)


NUMBER_FIELDS = _one_of(_by_field(NUMBERS))
VALUE_FIELDS = _one_of(_by_field(NUMBERS + POINTS))
REQUIRED_KEYS = _one_of(_by_field(REQUIRED))

# Numbers no field allows: every bound of the README's table is well inside +-1e7, integers
# beyond 2^63 are no seed.
BAD_FLOATS = st.one_of(st.floats(min_value=1e7, allow_infinity=True),
                       st.floats(max_value=-1e7, allow_infinity=True), st.just(float('nan')))
BAD_INTS = st.one_of(st.integers(min_value=10**19, max_value=10**25),
                     st.integers(max_value=-10**19, min_value=-10**25))
NOT_NUMBERS = st.one_of(st.none(), st.booleans(), st.text(max_size=30),
                        st.lists(st.integers(), max_size=3),
                        st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))
BAD_NAMES = st.one_of(
    st.text(min_size=65, max_size=300, alphabet='abc'),  # too long
    st.builds(lambda a, c, b: a + c + b, st.text(max_size=10), st.sampled_from(
        ['\x00', '\x07', '\n', '\r', '\x1b', '/', ' ', '\u2028', '\x7f', 'é', '\t']),
        st.text(max_size=10)),
    st.text(max_size=10).map(lambda t: '.' + t), st.text(max_size=10).map(lambda t: '-' + t),
    st.just(''), st.just('..'), st.just('../../escaped_by_name'))
SLOT = '__SLOT__'


def _bomb(levels: int, width: int) -> str:
    parts = ['&a0 ["lol", "lol"]']
    for i in range(1, levels + 1):
        parts.append(f'&a{i} [' + ', '.join([f'*a{i - 1}'] * width) + ']')
    return '[' + ', '.join(parts) + ']'


RAW = st.one_of(  # raw YAML text put where a number or a point was
    st.integers(1, 100).map(lambda k: '[' * k + '1' + ']' * k),
    st.integers(1, 100).map(lambda k: '{a: ' * k + '1' + '}' * k),
    st.builds(_bomb, st.integers(1, 9), st.integers(2, 10)),
    st.just('&r [*r]'), st.just('&m {a: *m}'), st.just('{? [a, b] : 1}'),
    st.just('{? {x: 1} : 1}'),
    st.integers(20, 500).map(lambda n: '9' * n),
    st.integers(20, 500).map(lambda n: '-' + '1' * n),
    st.sampled_from(['.nan', '.inf', '-.inf', '1.0e308', '-1.0e308', '1.0e999', 'null', '~',
                     '[]', '{}', 'true', 'yes', '!!binary aGk=', '!!timestamp 2001-01-01',
                     '!!python/name:os.system', '!!set {a: null}', '*undefined',
                     '!!str 1', '"\\0"', '"\\a\\b"', "'\\x07'"]),
    st.text(max_size=40).map(json.dumps),  # a double-quoted string, escapes and all
)


def _set(tree, path, value):
    node = tree
    with contextlib.suppress(KeyError, TypeError, IndexError):  # an earlier mutation's
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value


def _delete(tree, path):
    node = tree
    with contextlib.suppress(KeyError, TypeError, IndexError):
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]


@st.composite
def broken_files(draw) -> str:
    """Return the text of a scenario file broken by one to three mutations."""
    tree = copy.deepcopy(PAPER)
    raw = None
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(['number'] * 3 + ['type'] * 2 + ['raw'] * 2 +
                                    ['name', 'delete', 'key']))
        if kind == 'number':
            _set(tree, draw(NUMBER_FIELDS), draw(st.one_of(BAD_FLOATS, BAD_INTS)))
        elif kind == 'type':
            _set(tree, draw(VALUE_FIELDS), draw(NOT_NUMBERS))
        elif kind == 'name':
            _set(tree, ('name',), draw(BAD_NAMES))
        elif kind == 'raw' and raw is None:
            raw = draw(RAW)
            _set(tree, draw(VALUE_FIELDS), SLOT)
        elif kind == 'delete':
            _delete(tree, draw(REQUIRED_KEYS))
        else:
            path = draw(st.sampled_from(MAPPINGS))
            key = draw(st.one_of(st.text(max_size=20).filter(lambda k: k not in KNOWN_KEYS),
                                 st.integers(), st.none(), st.booleans()))
            node = tree
            with contextlib.suppress(KeyError, TypeError, IndexError):
                for k in path:
                    node = node[k]
                if isinstance(node, dict):
                    node[key] = draw(st.integers())
    text = yaml.dump(tree, Dumper=getattr(yaml, 'CSafeDumper', yaml.SafeDumper),
                     sort_keys=False, default_flow_style=None, width=10**6,
                     allow_unicode=draw(st.booleans()))
    if raw is not None:
        text = text.replace(f"'{SLOT}'", raw).replace(SLOT, raw)
    return text


def check(text: bytes, tmp: Path, trace: bool = False) -> tuple[int, str, str, float, float]:
    """Return (exit code, stdout, stderr, tracemalloc peak, seconds) of checking ``text``.

    The peak is measured only with ``trace`` (tracemalloc makes the check 5x slower).
    """
    path = tmp / 'fuzz.yaml'
    path.write_bytes(text)
    out, err = io.StringIO(), io.StringIO()
    if trace:
        tracemalloc.start()
    t0 = time.monotonic()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = check_scenario.main([str(path)])
        peak = tracemalloc.get_traced_memory()[1] if trace else 0.0
    finally:
        if trace:
            tracemalloc.stop()
    return code, out.getvalue(), err.getvalue(), peak, time.monotonic() - t0


def assert_one_error_line(path: Path, code: int, out: str, err: str) -> None:
    assert code == 2, (out, err)
    assert out == ''
    assert err.endswith('\n') and err.count('\n') == 1, repr(err[:500])
    line = err[:-1]
    assert line.startswith(f'error: {path}'), line[:200]
    assert len(line) <= MESSAGE_LIMIT, len(line)
    bad = [c for c in line if unicodedata.category(c) in ('Cc', 'Cf', 'Zl', 'Zp')]
    assert not bad, (bad, line)
    assert 'Traceback' not in line


@pytest.fixture(scope='module')
def tmp():
    with tempfile.TemporaryDirectory() as folder:
        yield Path(folder)


FUZZ = settings(max_examples=800, deadline=5_000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

pytestmark = pytest.mark.slow  # many random cases: 1 200 files, about 50 s in all


@FUZZ
@given(text=broken_files())
def test_every_broken_file_is_one_line_and_exit_2(tmp, text):
    code, out, err, _, _ = check(text.encode('utf-8', 'surrogatepass'), tmp)
    assert_one_error_line(tmp / 'fuzz.yaml', code, out, err)


@settings(FUZZ, max_examples=120)
@given(text=broken_files())
def test_broken_files_allocate_less_than_100_mb(tmp, text):
    code, out, err, peak, _ = check(text.encode('utf-8', 'surrogatepass'), tmp, trace=True)
    assert_one_error_line(tmp / 'fuzz.yaml', code, out, err)
    assert peak < PEAK_LIMIT, peak


@settings(FUZZ, max_examples=280)
@given(data=st.data())
def test_byte_noise_is_ok_or_one_line_and_exit_2(tmp, data):
    text = bytearray(PAPER_TEXT.encode())
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(text)))
        how = data.draw(st.sampled_from(['insert', 'replace', 'cut']))
        noise = data.draw(st.binary(min_size=1, max_size=8))
        if how == 'insert':
            text[at:at] = noise
        elif how == 'replace':
            text[at:at + len(noise)] = noise
        else:
            del text[at:at + data.draw(st.integers(1, 200))]
    code, out, err, _, _ = check(bytes(text), tmp)
    if code == 0:
        assert err == '' and out.count('\n') == 1 and ': ok: ' in out
    else:
        assert_one_error_line(tmp / 'fuzz.yaml', code, out, err)


def _big_files() -> dict[str, bytes]:
    paper = PAPER_TEXT
    return {
        '10MB_string': paper.replace('name: paper_section_v',
                                     'name: "' + 'x' * 10_000_000 + '"').encode(),
        'just_under_the_size_limit': paper.replace(
            'name: paper_section_v', 'name: "' + 'x' * 60_000 + '"').encode(),
        'many_values': (paper + 'extra: [' + ','.join(['1'] * 40_000) + ']\n').encode()[
            :65_000] + b']\n',
        'nesting_30000': paper.replace('w1: 5.0', 'w1: ' + '[' * 30000 + ']' * 30000).encode(),
        'alias_bomb_7_levels': (paper.replace('name: paper_section_v', 'name: ' + _bomb(7, 10))
                                ).encode(),
        'nesting_600': paper.replace('w1: 5.0', 'w1: ' + '[' * 600 + ']' * 600).encode(),
        'integer_of_400_digits': paper.replace('seed: 1}', 'seed: ' + '9' * 400 + '}').encode(),
        'nul_and_bel_in_the_name': paper.replace('name: paper_section_v',
                                                 'name: "a\\0b\\ac"').encode(),
        'complex_key': (paper + '? [a, b]\n: 1\n').encode(),
        'binary_garbage': bytes(range(256)) * 100,
    }


@pytest.mark.parametrize('name', list(_big_files()))
def test_the_worst_files_in_process(tmp, name):
    code, out, err, peak, seconds = check(_big_files()[name], tmp, trace=True)
    assert_one_error_line(tmp / 'fuzz.yaml', code, out, err)
    assert peak < PEAK_LIMIT, peak
    assert seconds < 20.0  # under tracemalloc; about 1 s without


CHILD_DATA_LIMIT = 400 * 2 ** 20
"""Bytes of data (heap and private mappings) the real executable may allocate on a bad file."""


def _limit_data() -> None:
    # A limit, not a measurement: a child's ru_maxrss also holds what the forking process
    # (this test run, gigabytes after the closed-loop tests) had mapped before exec.
    resource.setrlimit(resource.RLIMIT_DATA, (CHILD_DATA_LIMIT, CHILD_DATA_LIMIT))


def test_the_worst_files_through_the_executable(tmp_path):
    for name, data in _big_files().items():
        path = tmp_path / f'{name}.yaml'
        path.write_bytes(data)
        t0 = time.monotonic()
        proc = subprocess.run([str(BIN / 'check_scenario'), str(path)], capture_output=True,
                              text=True, timeout=60, env={**os.environ, 'PYTHONUTF8': '1'},
                              preexec_fn=_limit_data)
        assert time.monotonic() - t0 < 30, name
        # Over the limit it would fail with a MemoryError traceback, not one line.
        assert_one_error_line(path, proc.returncode, proc.stdout, proc.stderr)


def test_the_data_limit_bites():
    """The limit above is real: a child that allocates more than it fails."""
    proc = subprocess.run([sys.executable, '-c', f'b = bytearray({2 * CHILD_DATA_LIMIT})'],
                          capture_output=True, text=True, timeout=60, preexec_fn=_limit_data)
    assert proc.returncode != 0 and 'MemoryError' in proc.stderr
