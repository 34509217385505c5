"""Process faults: a launcher killed outright, a stage stopped for longer than the timeout.

SIGKILL of the launcher must not leave a node running (they die with it: the kernel's
parent-death signal and a watcher thread) nor an empty log (written line by line); a
pursuit stopped (SIGSTOP) for longer than the lockstep timeout makes the sim step without
it, and the launcher then reports the run as degraded (exit 3) with the steps affected.
"""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import time

from conftest import BIN, subprocess_env
import psutil
import pytest
import yaml

from mp_bringup.bag import summarize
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
        wait_for(lambda: not any(running(p) for p in pids.values()), 30,
                 f'the nodes to stop: {[n for n, p in pids.items() if running(p)]}')
        print(f'every node gone {time.monotonic() - t0:.1f} s after the SIGKILL')
        for name in NODES:
            lines = (out / 'logs' / f'{name}.log').read_text().splitlines()
            assert lines, f'{name}.log is empty'
        assert 'entered S' in sim_log(out)
        # The recorder was stopped by SIGTERM, so it closed its bag: complete and readable.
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
    assert status['lockstep_timeouts'] == len(steps) >= 2  # 2.6 s stopped, 1 s timeout
    assert all(late == [2] for _, late in steps)
    assert all(2.0 <= t <= 6.0 for t, _ in steps)
    line = next(ln for ln in text.splitlines() if 'the run is degraded' in ln)
    assert f'{len(steps)} lockstep timeouts' in line and 'pursuer_2' in line
    assert f'{steps[0][0]:.2f}' in line
    assert (out / 'summary.txt').is_file()  # the bag is complete: the report is written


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
