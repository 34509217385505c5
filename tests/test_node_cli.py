"""The node executables on bad input: one line on stderr naming what and why, exit code 2."""

import os
import signal
import subprocess
import time

from conftest import BIN, subprocess_env
import pytest
import yaml

from mp_msgs_py.scenario import scenario_path

pytestmark = pytest.mark.ros

# (executable, --ros-args, the line expected on stderr). The ranges and types are the nodes'
# parameter descriptors as their sources declare them.
BAD_PARAMETERS = [
    ('sim', ['-p', 'real_time_factor:=-1.0'],
     'sim: error: parameter real_time_factor: -1.0 is out of range [0, 1000]'),
    ('sim', ['-p', 'marker_rate:=abc'],
     "sim: error: parameter marker_rate: 'abc' is a string, expected a double"),
    ('sim', ['-p', 'real_time_factor:=2'],
     'sim: error: parameter real_time_factor: 2 is an integer, expected a double '
     '(write 2.0)'),
    ('tracker', ['-p', 'lockstep:=3'],
     'tracker: error: parameter lockstep: 3 is an integer, expected a bool'),
    ('planner', ['-p', 'replan_rate:=1000.0'],
     'planner: error: parameter replan_rate: 1000.0 is out of range [0.01, 100]'),
    ('planner', ['-p', 'hypothesis_events:=0'],
     'planner: error: parameter hypothesis_events: 0 is out of range [1, 100]'),
    ('pursuit', ['-p', 'pursuer:=-5'],
     'pursuit: error: parameter pursuer: -5 is out of range [-1, 1000]'),
    ('pursuit', ['-p', 'control_rate:=fast'],
     "pursuit: error: parameter control_rate: 'fast' is a string, expected a double"),
    ('recorder', ['-p', 'discovery_period:=0.0'],
     'recorder: error: parameter discovery_period: 0.0 is out of range [0.01, 10]'),
]

# A name the node does not have, given to it on the command line (for every node, or for this
# one by name): a typo, not a parameter to ignore. Known once the node has declared its own,
# so among the lines it logs as it starts; the recorder removes the bag it had opened.
UNKNOWN_PARAMETERS = [
    ('sim', ['-p', 'cmd_timout:=1.0'],
     "sim: error: parameter cmd_timout: unknown (did you mean 'cmd_timeout'?)"),
    ('tracker', ['-p', 'tracker:k_confirm_at:=2'],
     "tracker: error: parameter k_confirm_at: unknown (did you mean 'k_confirm'?)"),
    ('recorder', ['-p', 'ouptut:=bag'],
     "recorder: error: parameter ouptut: unknown (did you mean 'output'?)"),
]

BAD_ROS_ARGS = [
    (['-p', 'real_time_factor'],
     "sim: error: --ros-args: Couldn't parse parameter override rule: '-p real_time_factor'"),
    (['--params-file', '/nonexistent/params.yaml'],
     "sim: error: --ros-args: Couldn't parse params file: "
     "'--params-file /nonexistent/params.yaml'"),
    (['--no-such-flag'], 'sim: error: unknown ROS arguments: --no-such-flag'),
]


def run_node(exe: str, ros_args: list[str], tmp_path, domain: int,
             cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / exe), '--ros-args', *ros_args], capture_output=True,
                          text=True, timeout=60, env=subprocess_env(domain, tmp_path), cwd=cwd)


@pytest.mark.parametrize('exe, args, expected', BAD_PARAMETERS,
                         ids=[f'{e}-{a[1]}' for e, a, _ in BAD_PARAMETERS])
def test_bad_parameter_is_one_line_and_exit_2(exe, args, expected, tmp_path, ros_domain):
    # The recorder runs in tmp_path: with a good parameter it would create its bag there.
    proc = run_node(exe, args, tmp_path, ros_domain, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [expected]
    assert proc.stdout == ''


@pytest.mark.parametrize('exe, args, expected', UNKNOWN_PARAMETERS,
                         ids=[f'{e}-{a[1]}' for e, a, _ in UNKNOWN_PARAMETERS])
def test_an_unknown_parameter_is_refused_with_the_nearest_name(exe, args, expected, tmp_path,
                                                               ros_domain):
    proc = run_node(exe, args, tmp_path, ros_domain, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if not line.startswith('[INFO]')]
    assert errors == [expected], proc.stderr
    # Nothing left behind: a retry with the name mended must not find 'bag exists'.
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('args, expected', BAD_ROS_ARGS, ids=[a[0] for a, _ in BAD_ROS_ARGS])
def test_unusable_ros_args_are_one_line_and_exit_2(args, expected, tmp_path, ros_domain):
    proc = run_node('sim', args, tmp_path, ros_domain)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(expected), proc.stderr


def test_a_good_parameter_is_taken(tmp_path, ros_domain):
    """The control: the same parameters with good values run the node to its end."""
    scenario = tmp_path / 'short.yaml'
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = 1.0
    scenario.write_text(yaml.safe_dump(tree))
    # With a parameter for another node (as a shared command line gives), which it leaves.
    proc = run_node('sim', ['-p', f'scenario:={scenario}', '-p', 'real_time_factor:=0.0',
                            '-p', 'marker_rate:=2.0', '-p', 'tracker:k_confirm:=2'], tmp_path,
                    ros_domain)
    assert proc.returncode == 0, proc.stderr
    assert 'error' not in proc.stderr


@pytest.mark.parametrize('exe, argv, stray', [
    ('sim', ['-p', 'scenario:=paper_open'], '-p scenario:=paper_open'),
    ('sim', ['scenario:=paper_open'], 'scenario:=paper_open'),  # rcl: a (deprecated) remap
    ('pursuit', ['--bogus-flag'], '--bogus-flag'),
    ('tracker', ['extra', '--ros-args', '-p', 'lockstep:=true'], 'extra'),
    ('planner', ['--ros-args', '-p', 'replan_rate:=2.0', '--', 'after'], 'after'),
])
def test_arguments_that_are_not_ros_arguments_are_refused(exe, argv, stray, tmp_path,
                                                          ros_domain):
    # Once they ran the node with its defaults (the default scenario for paper_open).
    proc = subprocess.run([str(BIN / exe), *argv], capture_output=True, text=True, timeout=60,
                          env=subprocess_env(ros_domain, tmp_path))
    assert proc.returncode == 2, proc.stderr
    ours = [line for line in proc.stderr.splitlines() if not line.startswith('[WARN]')]
    plural = 's' if ' ' in stray else ''
    assert ours == [f'{exe}: error: unexpected argument{plural} {stray}: the node takes ROS '
                    f'arguments only, after --ros-args ({exe} --ros-args -p NAME:=VALUE -r '
                    'FROM:=TO ...)']


def test_a_value_the_node_refuses_itself_is_one_line_and_exit_2(tmp_path, ros_domain):
    """A rule beyond the descriptor's range (mp_msgs_py.config.ConfigError), same report."""
    proc = run_node('pursuit', ['-r', '__ns:=/pursuer_0', '-p', 'handover:=4.9'], tmp_path,
                    ros_domain)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('pursuit: error: parameter handover: 4.9'), \
        proc.stderr


@pytest.mark.parametrize('exe, args, expected', [
    ('recorder', ['-p', 'storage:=foo'],
     "recorder: error: parameter storage: must be one of mcap, sqlite3, got 'foo'"),
    ('recorder', ['-p', 'exclude:=a('],
     "recorder: error: parameter exclude: 'a(' is not a regular expression: missing ), "
     'unterminated subpattern at position 1'),
    ('recorder', ['-p', 'output:=afile/bag'],
     'recorder: error: parameter output: afile is a file, not a folder: no bag can go in it'),
    ('recorder', ['-p', 'output:=old'],
     'recorder: error: parameter output: old exists: a bag is never overwritten'),
    ('sim', ['-p', 'status_file:=afile/status.json'],
     'sim: error: parameter status_file: {tmp}/afile is not a folder this node can write in'),
], ids=['storage', 'exclude', 'output-under-a-file', 'output-exists', 'status-under-a-file'])
def test_a_file_or_choice_that_cannot_work_is_refused_at_start(exe, args, expected, tmp_path,
                                                              ros_domain):
    """Before the node records or simulates anything (the sim's, after the whole run, before)."""
    (tmp_path / 'afile').write_text('')
    (tmp_path / 'old').mkdir()
    proc = run_node(exe, args, tmp_path, ros_domain, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [expected.format(tmp=tmp_path)]


@pytest.mark.parametrize('exe', ['tracker', 'planner'])
def test_a_stage_on_the_wall_clock_runs_idle_and_stops_on_sigterm(exe, tmp_path, ros_domain):
    """Started alone (use_sim_time false), as ``ros2 run`` does: idle, and it stops.

    Its cadence starts at the epoch's seconds: the tracker stepped through every instant
    since 1970 (100 % CPU, deaf to SIGTERM until killed).
    """
    proc = subprocess.Popen([str(BIN / exe)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=subprocess_env(ros_domain, tmp_path))
    try:
        time.sleep(3.0)  # started, and its timer has fired some times
        assert proc.poll() is None, proc.stdout.read()
        cpu = _cpu_seconds(proc.pid)
        time.sleep(2.0)
        busy = _cpu_seconds(proc.pid) - cpu
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=15)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert proc.returncode == 0, out
    assert busy < 1.0, f'{exe} used {busy:.2f} s of CPU in 2 s idle'


def _cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of process ``pid`` (Linux /proc)."""
    fields = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
