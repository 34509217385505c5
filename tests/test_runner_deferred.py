"""The in-process runner's Deferred messages against real rclpy messages: the same run."""

import dataclasses

import numpy as np
import pytest

from mp_bringup.runner import run_in_process, stage_configs
from mp_msgs_py.scenario import load_scenario


def assert_same(a, b):
    for name in ('pursuers', 'targets'):
        x, y = getattr(a, name), getattr(b, name)
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x), name
    for name in ('detections', 'tracks'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ('captures', 'exits', 'collisions', 'confirmed', 'modes', 'end_time'):
        assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize('strategy', ['paper', 'catch'])
def test_deferred_messages_make_the_run_of_real_messages(strategy):
    # To 48 s: a capture, and a pursuit still going at the end (its mode is not the first
    # one: a message read late must hold what was published, not what the stage holds now).
    sc = dataclasses.replace(load_scenario('paper'), duration=48.0)
    configs = stage_configs({'planner': {'strategy': strategy}})
    real = run_in_process(sc, configs, deferred=False)
    assert len(real.captures) >= 1 and any(m == 'pursue' for _, _, m in real.modes)
    assert_same(run_in_process(sc, configs), real)
