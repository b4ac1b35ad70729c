"""Window selection and the O(n) kernels on long traces, against direct per-sample formulas.

The reference engine is too slow for long traces, so these tests compare the kernels with a
direct transcription of the definitions (one numpy reduction per sample) on traces long
enough to exercise every code path: the uniform fast path and its exact verification, the
general (non-uniform) path, van Herk blocks with large windows, the blocked suffix scan and
its second level (n > 64 * 64), and binary lifting with long windows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.semantics import reference, until
from mtlfalsify.semantics._common import window_constants
from mtlfalsify.semantics.until import until_signal
from mtlfalsify.semantics.windows import future_windows, window_reduce
from mtlfalsify.syntax import ast

INF = math.inf


def brute_bounds(times, interval):
    lo, hi = [], []
    listed = [float(t) for t in times]
    for i in range(len(listed)):
        window = reference.future_window(listed, i, interval)
        lo.append(window[0] if window else len(listed))
        hi.append(window[-1] if window else len(listed) - 1)
    return np.array(lo), np.array(hi)


def naive_reduce(values, lo, hi, op, identity):
    out = np.full(values.shape, identity)
    for i in range(values.shape[-1]):
        if lo[i] <= hi[i]:
            out[..., i] = op.reduce(values[..., lo[i] : hi[i] + 1], axis=-1)
    return out


def naive_until(phi, psi, lo, hi, variant):
    out = np.full(phi.shape, -INF)
    for i in range(phi.shape[-1]):
        for j in range(lo[i], hi[i] + 1):
            start, stop = {"strict": (i + 1, j), "non-strict": (i, j), "inclusive": (i, j + 1)}[
                variant
            ]
            between = phi[..., start:stop].min(axis=-1) if stop > start else INF
            out[..., i] = np.maximum(out[..., i], np.minimum(psi[..., j], between))
    return out


TIME_KINDS = {
    "integer": lambda n, rng: np.arange(n, dtype=float),
    "decimal": lambda n, rng: np.arange(n) * 0.1,
    "jittered": lambda n, rng: (
        np.arange(n) * 0.1 + rng.uniform(-3e-10, 3e-10, n) * (np.arange(n) > 0)
    ),
    "non-uniform": lambda n, rng: np.cumsum(rng.uniform(0.05, 0.2, n)),
}


@settings(max_examples=150, deadline=None)
@given(
    kind=st.sampled_from(sorted(TIME_KINDS)),
    n=st.integers(1, 120),
    lo=st.integers(0, 30).map(lambda v: v / 10),
    width=st.one_of(st.integers(0, 40).map(lambda v: v / 10), st.just(INF)),
    seed=st.integers(0, 2**16),
)
def test_window_bounds_follow_the_rule_on_every_path(kind, n, lo, width, seed):
    times = TIME_KINDS[kind](n, np.random.default_rng(seed))
    interval = ast.Interval(lo, lo + width)
    windows = future_windows(times, *window_constants(interval))
    expected_lo, expected_hi = brute_bounds(times, interval)
    got_lo, got_hi = windows.bounds()
    nonempty = expected_lo <= expected_hi
    np.testing.assert_array_equal(got_lo <= got_hi, nonempty)
    np.testing.assert_array_equal(got_lo[nonempty], expected_lo[nonempty])
    np.testing.assert_array_equal(got_hi[nonempty], expected_hi[nonempty])


def test_uniform_path_is_taken_for_regular_decimal_steps_and_verified_otherwise():
    times = np.arange(1000) * 0.1
    assert future_windows(times, *window_constants(ast.Interval(0.3, 0.7))).offsets == (3, 7)
    assert future_windows(times, *window_constants(ast.Interval(0.2))).offsets == (2, None)
    assert future_windows(times, *window_constants(ast.Interval(0.25, 0.28))).offsets[0] == 3
    # a jitter of 2e-9 at one sample breaks the constant offsets: the general path is exact
    jittered = times.copy()
    jittered[500] += 2e-9
    windows = future_windows(jittered, *window_constants(ast.Interval(0.0, 0.3)))
    assert windows.offsets is None
    np.testing.assert_array_equal(
        windows.bounds()[1], brute_bounds(jittered, ast.Interval(0, 0.3))[1]
    )


CASES = [
    # (kind, n, interval): long windows, block boundaries, the two-level scan
    ("integer", 700, ast.Interval(0, 150)),
    ("integer", 700, ast.Interval(37, 300)),
    ("integer", 1200, ast.Interval()),
    ("integer", 1200, ast.Interval(3)),
    ("decimal", 400, ast.Interval(0.5, 7.3)),
    ("non-uniform", 600, ast.Interval(0.3, 9.0)),
    ("non-uniform", 600, ast.Interval(1.0)),
    ("non-uniform", 300, ast.Interval(0.0, 0.12)),
]


@pytest.mark.parametrize(("kind", "n", "interval"), CASES)
@pytest.mark.parametrize("batched", [False, True])
def test_window_min_max_on_long_traces(kind, n, interval, batched):
    rng = np.random.default_rng(n)
    times = TIME_KINDS[kind](n, rng)
    values = rng.integers(-50, 50, size=(2, n) if batched else n).astype(float)
    windows = future_windows(times, *window_constants(interval))
    lo, hi = brute_bounds(times, interval)
    for op, identity in ((np.minimum, INF), (np.maximum, -INF)):
        np.testing.assert_array_equal(
            window_reduce(values, windows, op), naive_reduce(values, lo, hi, op, identity)
        )


@pytest.mark.parametrize(("kind", "n", "interval"), [c for c in CASES if c[1] <= 700])
@pytest.mark.parametrize("variant", ["strict", "non-strict", "inclusive"])
@pytest.mark.parametrize("looped_window", [until._LOOPED_WINDOW, 0])  # both van Herk layouts
def test_until_kernels_on_long_traces(kind, n, interval, variant, looped_window, monkeypatch):
    monkeypatch.setattr(until, "_LOOPED_WINDOW", looped_window)
    rng = np.random.default_rng(n + 1)
    times = TIME_KINDS[kind](n, rng)
    phi = rng.integers(-20, 30, size=(2, n)).astype(float)
    psi = rng.integers(-30, 20, size=(2, n)).astype(float)
    windows = future_windows(times, *window_constants(interval))
    lo, hi = brute_bounds(times, interval)
    # inclusive: the plan's rewrite, non-strict with psi & phi (min(psi, phi)), the same floats
    inclusive = variant == "inclusive"
    operand = np.minimum(psi, phi) if inclusive else psi
    np.testing.assert_array_equal(
        until_signal(phi, operand, windows, variant == "strict"),
        naive_until(phi, psi, lo, hi, variant),
    )


def test_unbounded_until_two_level_scan():
    n = 4100  # sqrt blocks of 64: 65 blocks, so the block carries take a second scan level
    rng = np.random.default_rng(7)
    phi = rng.integers(-5, 40, size=n).astype(float)
    psi = rng.integers(-40, 5, size=n).astype(float)
    windows = future_windows(np.arange(n, dtype=float), *window_constants(ast.Interval()))
    # unbounded non-strict until satisfies N_i = max(psi_i, min(phi_i, N_{i+1}))
    expected = np.empty(n)
    carry = -INF
    for i in range(n - 1, -1, -1):
        carry = max(psi[i], min(phi[i], carry))
        expected[i] = carry
    np.testing.assert_array_equal(until_signal(phi, psi, windows, False), expected)
