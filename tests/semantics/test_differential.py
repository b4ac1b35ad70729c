"""Differential tests: the fast engine equals the definitional reference exactly.

Both engines compute min/max of the same floats (arithmetic is shared), so equality is exact
(``assert_array_equal``), not approximate. Also: the Boolean semantics agrees with the sign of
robustness wherever robustness is non-zero, and a batch evaluates like its traces one by one.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from mtlfalsify.semantics import reference
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, compile_formula
from tests.semantics.strategies import assert_same_signal, traces_and_formulas

SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=traces_and_formulas())
def test_fast_engine_equals_reference(until, case):
    trace, formula = case
    monitor = compile_formula(formula, until=until)
    expected = reference.robustness_signal(formula, trace, until=until)
    actual = monitor.robustness_signal(trace)
    assert actual.dtype == np.float64
    assert_same_signal(actual, expected, formula)
    np.testing.assert_array_equal(
        monitor.satisfaction_signal(trace),
        reference.satisfaction_signal(formula, trace, until=until),
    )


@SETTINGS
@given(case=traces_and_formulas())
def test_boolean_semantics_agrees_with_sign_of_robustness(case):
    trace, formula = case
    for until in UNTIL_VARIANTS:
        monitor = compile_formula(formula, until=until)
        rho = monitor.robustness_signal(trace)
        holds = monitor.satisfaction_signal(trace)
        assert holds.dtype == np.bool_
        assert holds.shape == rho.shape
        np.testing.assert_array_equal(holds[rho > 0], True)
        np.testing.assert_array_equal(holds[rho < 0], False)


@settings(max_examples=100, deadline=None)
@given(case=traces_and_formulas(batched=True))
def test_batch_evaluates_like_each_trace(case):
    trace, formula = case
    monitor = compile_formula(formula)
    batch = monitor.robustness_signal(trace)
    assert batch.shape == (trace.batch_size, len(trace))
    for b in range(trace.batch_size):
        assert_same_signal(batch[b], monitor.robustness_signal(trace.select(b)), formula)
