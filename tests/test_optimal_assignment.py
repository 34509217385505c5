"""The optimal assignment (optimal_assignment.py) against scipy's, which it stands in for."""

import math
import re
import subprocess
import sys

from conftest import ROOT
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment as scipy_assignment

from mp_msgs_py.optimal_assignment import linear_sum_assignment


def same(cost) -> None:
    """Assert that both give the same rows and columns, of the same dtype, for ``cost``.

    Or the same error: scipy's, for a matrix it refuses.
    """
    try:
        want = scipy_assignment(cost)
    except (TypeError, ValueError) as exc:
        with pytest.raises(type(exc), match=re.escape(str(exc))):
            linear_sum_assignment(cost)
        return
    got = linear_sum_assignment(cost)
    for w, g in zip(want, got):
        assert g.dtype == w.dtype
        assert np.array_equal(g, w), (cost, want, got)


# Small integers make ties, where only scipy's own rule picks the answer; infinities and
# NaN anywhere in the row are scipy's to judge.
values = st.one_of(st.integers(-3, 3).map(float), st.floats(-1e6, 1e6),
                   st.sampled_from([0.0, -0.0, 1e-300, -1e-300]),
                   st.sampled_from([math.inf, -math.inf, math.nan]))


@settings(max_examples=400, deadline=None)
@given(st.lists(values, min_size=1, max_size=12), st.booleans())
def test_one_row_or_column_is_scipys_answer(entries, row):
    cost = np.array(entries)[None, :] if row else np.array(entries)[:, None]
    same(cost)


@pytest.mark.parametrize('dtype', [np.int64, np.int32, np.float32, np.float16])
def test_other_dtypes_are_scipys_answer(dtype):
    rng = np.random.default_rng(1)
    for n in range(1, 8):
        same(rng.integers(0, 3, (1, n)).astype(dtype))
        same(rng.integers(0, 3, (n, 1)).astype(dtype))


@pytest.mark.parametrize('cost', [
    np.array([[2 ** 53 + 1, 2 ** 53]]),  # equal as the doubles scipy rounds them to
    np.array([[1.0, 0.5]], dtype=np.longdouble),  # refused by scipy
])
def test_what_scipy_rounds_or_refuses_is_scipys(cost):
    same(cost)


@pytest.mark.parametrize('shape', [(2, 3), (3, 2), (4, 4), (5, 1), (1, 5)])
def test_larger_problems_are_scipys(shape):
    # Larger shapes are passed to scipy as they are: nothing of the one-row answer leaks.
    rng = np.random.default_rng(2)
    for _ in range(50):
        same(rng.integers(0, 4, shape).astype(float))


@pytest.mark.parametrize('cost', [
    [[np.inf, 1.0, np.inf]],  # an infinite cost scipy may skip: its answer
    [[np.nan, 1.0]],
    [[np.inf, np.inf]],  # infeasible
    [[-np.inf, 1.0]],
    np.zeros((0, 3)),
    [1.0, 2.0],  # not a matrix
])
def test_anything_else_is_scipys_answer_or_error(cost):
    same(np.asarray(cost))


def test_a_single_row_does_not_import_scipy_optimize():
    code = ('import sys; from mp_msgs_py.optimal_assignment import linear_sum_assignment as f; '
            'f([[3.0, 1.0, 2.0]]); f([[2.0], [0.5]]); '
            'print("scipy.optimize" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60, check=True)
    assert out.stdout.strip() == 'False'
