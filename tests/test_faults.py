"""Process faults: a launcher killed outright, a stage stopped for longer than the timeout.

SIGKILL of the launcher must not leave a node running (they die with it: the kernel's
parent-death signal and a watcher thread) nor an empty log (written line by line); a
pursuit stopped (SIGSTOP) for longer than the lockstep timeout makes the sim step without
it, and the launcher then reports the run as degraded (exit 3) with the steps affected; a
pursuit or the planner killed under ``--respawn`` is started again and the capture is
still made.
"""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import time

from conftest import BIN, subprocess_env
import numpy as np
import psutil
import pytest
import yaml

from mp_bringup.bag import is_complete, summarize
from mp_bringup.run_data import load_run
from mp_msgs_py.scenario import scenario_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NODES = {'recorder', 'tracker', 'planner', 'sim', *(f'pursuit_{i}' for i in range(5))}


def short_scenario(tmp_path: Path, duration: float) -> Path:
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = duration
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')


def started_pids(text: str) -> dict[str, int]:
    return {m[1]: int(m[2]) for m in re.finditer(r'^marco_polo: started (\S+) \(pid (\d+)\)',
                                                  text, re.MULTILINE)}


def running(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def launch(tmp_path: Path, ros_domain: int, *args: str) -> tuple[subprocess.Popen, Path, Path]:
    out = tmp_path / 'out'
    stdout = tmp_path / 'launcher.txt'
    with open(stdout, 'w') as f:
        proc = subprocess.Popen([str(BIN / 'marco_polo'), '--output', str(out), '--no-animation',
                                 '--time-limit', '200', *args], stdout=f,
                                stderr=subprocess.STDOUT, env=subprocess_env(ros_domain, tmp_path))
    return proc, out, stdout


def sim_log(out: Path) -> str:
    log = out / 'logs' / 'sim.log'
    return log.read_text() if log.exists() else ''


def test_sigkill_of_the_launcher_takes_every_node_with_it(tmp_path, ros_domain):
    proc, out, stdout = launch(tmp_path, ros_domain, '--scenario',
                               str(short_scenario(tmp_path, 60.0)))
    pids: dict[str, int] = {}
    try:
        wait_for(lambda: len(started_pids(stdout.read_text())) == 9, 60, 'nine nodes')
        pids = started_pids(stdout.read_text())
        assert set(pids) == NODES
        wait_for(lambda: 'target_0 entered S' in sim_log(out), 90, 'the sim stepping')
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        t0 = time.monotonic()
        others = {n: p for n, p in pids.items() if n != 'recorder'}
        wait_for(lambda: not any(running(p) for p in others.values()), 20,
                 f'the nodes to stop: {[n for n, p in others.items() if running(p)]}')
        took = time.monotonic() - t0
        wait_for(lambda: not running(pids['recorder']), 30, 'the recorder to stop')
        print(f'every node but the recorder gone {took:.1f} s after the SIGKILL, the '
              f'recorder {time.monotonic() - t0:.1f} s')
        # A node still running ORPHAN_GRACE after SIGTERM wrote where it was stuck (once
        # seen: the recorder, ended by the grace with its bag open; it now has the bag
        # repaired once it is gone). Printed: what held it is not known.
        for f in (tmp_path / 'ros_log').glob('*_stuck.txt'):
            print(f.read_text())
        for name in NODES:
            lines = (out / 'logs' / f'{name}.log').read_text().splitlines()
            assert lines, f'{name}.log is empty'
        assert 'entered S' in sim_log(out)
        # Stopped by SIGTERM, the recorder closed its bag (or, stuck, had it repaired):
        # complete and readable.
        wait_for(lambda: is_complete(out / 'bag'), 20, 'a complete bag')
        topics = {t.topic: t.count for t in summarize(out / 'bag')[0]}
        assert topics['/clock'] > 20
    finally:
        proc.kill()
        for pid in pids.values():
            if running(pid):
                os.kill(pid, signal.SIGKILL)


def test_a_pursuit_stopped_past_the_lockstep_timeout_makes_a_degraded_run(tmp_path, ros_domain):
    proc, out, stdout = launch(tmp_path, ros_domain, '--scenario',
                               str(short_scenario(tmp_path, 6.0)), '-p',
                               'sim.lockstep_timeout=1.0')
    pids: dict[str, int] = {}
    try:
        wait_for(lambda: 'target_0 entered S' in sim_log(out), 120, 'the sim stepping')
        pids = started_pids(stdout.read_text())
        os.kill(pids['pursuit_2'], signal.SIGSTOP)
        time.sleep(2.6)
        os.kill(pids['pursuit_2'], signal.SIGCONT)
        assert proc.wait(timeout=120) == 3, stdout.read_text()[-3000:]
    finally:
        proc.kill()
        for pid in pids.values():
            if running(pid):
                os.kill(pid, signal.SIGKILL)
    text = stdout.read_text()
    assert text.rstrip().endswith('marco_polo: run degraded (exit 3)'), text[-2000:]
    status = json.loads((out / 'sim_status.json').read_text())
    steps = status['timed_out_steps']
    assert status['lockstep_timeouts'] == len(steps)
    # The stop's: from target_0's entry (t = 2 s) on, pursuer_2's alone (2.6 s, 1 s timeout).
    stopped = [(t, late) for t, late in steps if t >= 2.0]
    assert len(stopped) >= 2 and all(late == [2] and t <= 6.0 for t, late in stopped), steps
    # Before it none: not the first step either, the stages' warm-up, which waits
    # sim.start_timeout (its planning from scratch once took longer than this test's 1 s on
    # a loaded machine, every pursuer late, in 2 of 26 runs).
    assert all(t >= 2.0 for t, _ in steps), steps
    line = next(ln for ln in text.splitlines() if 'the run is degraded' in ln)
    assert f'{len(steps)} lockstep timeouts' in line and 'pursuer_2' in line
    assert f'{steps[0][0]:.2f}' in line
    assert (out / 'summary.txt').is_file()  # the bag is complete: the report is written


@pytest.mark.parametrize('node, late', [('pursuit_3', [3]), ('planner', [0, 1, 2, 3, 4])])
def test_a_killed_stage_is_restarted_and_the_run_still_catches(tmp_path, ros_domain, node,
                                                                  late):
    # pursuer_3 catches target_0 at 37.85 s in the default run; the node is killed outright
    # once t >= 15 s, long before. Without the planner every pursuit waits for it. A
    # restarted planner has lost what it had planned, so the capture may come later.
    proc, out, stdout = launch(tmp_path, ros_domain, '--scenario',
                               str(short_scenario(tmp_path, 60.0)), '-p',
                               'sim.lockstep_timeout=1.0', '--respawn', node,
                               '--respawn-delay', '0.5')
    pids: dict[str, int] = {}
    try:
        wait_for(lambda: 'target_1 entered S' in sim_log(out), 150, 'the sim at t = 15 s')
        pids = started_pids(stdout.read_text())
        os.kill(pids[node], signal.SIGKILL)
        wait_for(lambda: f'restarted {node} (pid' in stdout.read_text(), 30, 'the restart')
        assert proc.wait(timeout=200) == 3, stdout.read_text()[-3000:]
    finally:
        proc.kill()
        for pid in [*pids.values(), *started_pids(stdout.read_text()).values()]:
            if running(pid):
                os.kill(pid, signal.SIGKILL)
    text = stdout.read_text()
    assert f"node '{node}' stopped with signal 9 before the run ended; restarting it in " \
        '0.5 s (restart 1 of at most 3)' in text, text[-3000:]
    new_pid = int(re.search(rf'restarted {node} \(pid (\d+)\)', text)[1])
    assert new_pid != pids[node]
    line = next(ln for ln in text.splitlines() if 'the run is degraded' in ln)
    assert line.endswith(f'restarted {node} 1 time'), line
    assert text.rstrip().endswith('marco_polo: run degraded (exit 3)')
    log = (out / 'logs' / f'{node}.log').read_text()
    before, after = log.split('--- marco_polo: restart 1 ---\n')
    assert before.strip() and after.strip()  # the first process's lines are kept
    status = json.loads((out / 'sim_status.json').read_text())
    # While it was down the sim stepped without the pursuits it held up, after t = 15 s.
    assert status['lockstep_timeouts'] >= 1
    # (Not the first step: it waits sim.start_timeout, as in the test above.)
    assert all(set(who) <= set(late) and t >= 15.0
               for t, who in status['timed_out_steps']), status['timed_out_steps']
    restarted_at = status['timed_out_steps'][-1][0]
    run = load_run(out / 'bag')
    # After the restart pursuer_3 is driven (by its pursuit, on the planner's plan), and
    # the robots catch: pursuer_3 target_0 when its pursuit restarted (the planner kept its
    # decisions); some target when the planner did (it decides afresh).
    rows = run.pursuers[3]
    later = rows[rows[:, 0] > restarted_at + 0.5]
    assert np.hypot(*(later[-1, 1:3] - later[0, 1:3])) > 0.5
    caught = {c.target_id for c in run.captures if c.stamp > restarted_at}
    assert (0 in caught) if node.startswith('pursuit') else caught, (
        run.captures, status, after[-3000:])


def test_respawn_refuses_the_nodes_whose_state_is_the_run():
    from mp_bringup.launcher import node_specs, respawn_names
    from mp_msgs_py.scenario import load_scenario
    scenario = load_scenario('paper')
    specs = node_specs(scenario, scenario.source, Path('bag'), True)
    assert respawn_names(specs, ['planner', 'pursuit']) == {
        'planner', *(f'pursuit_{i}' for i in range(5))}
    for name in ('sim', 'recorder', 'tracker'):
        with pytest.raises(ValueError, match=f'--respawn: {name} cannot be restarted: '):
            respawn_names(specs, [name])
    with pytest.raises(ValueError, match="--respawn: no node 'pursuit_9' in this run"):
        respawn_names(specs, ['pursuit_9'])


@pytest.mark.parametrize('args, message', [
    (['--respawn', 'tracker'], 'tracker cannot be restarted: a new tracker would number'),
    (['--respawn', 'nobody'], "no node 'nobody' in this run"),
    (['--respawn', 'planner', '--respawn-limit', '0'], '--respawn-limit in [1, 1000]'),
    (['--respawn', 'planner', '--in-process'], '--in-process has none'),
])
def test_respawn_mistakes_get_one_line_and_exit_2(tmp_path, args, message):
    done = subprocess.run([str(BIN / 'marco_polo'), '--output', str(tmp_path / 'o'), *args],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count('\n') == 1 and message in done.stderr, done.stderr
    assert not (tmp_path / 'o').exists()


def test_a_clean_run_is_not_degraded(tmp_path):
    from mp_bringup.launcher import degradation
    status = tmp_path / 's.json'
    status.write_text(json.dumps({'lockstep_timeouts': 0, 'timed_out_steps': [],
                                  'recorder_wait_timeouts': 0}))
    assert degradation(status) is None
    status.write_text(json.dumps({'lockstep_timeouts': 1, 'timed_out_steps': [[2.5, [0, 3]]],
                                  'recorder_wait_timeouts': 2}))
    why = degradation(status)
    assert '1 lockstep timeouts' in why and 't = 2.50 s' in why and 'pursuer_3' in why
    assert '2 waits for the recorder timed out' in why
    assert 'no readable status' in degradation(tmp_path / 'missing.json')
