"""The online monitor's compiled kernels (numba): streaming windows and their exact checks.

:func:`push_reduce` and :func:`push_until` are the column-at-a-time van Herk steps behind
:class:`~mtlfalsify.online.sliding.SlidingReduce` and
:class:`~mtlfalsify.online.sliding.SlidingUntil` (that module explains the blocks);
:func:`uniform_windows` verifies that a run of future windows has fixed offsets. They compare
and select floats only (min, max, the same float64 sums as the vectorised code), so their
results are bit for bit those of the numpy code they replace. Each kernel has one signature
(2-D arrays of any layout), so it compiles once, at the first import of this module, and
numba caches the machine code on disk; the monitor imports this module only when the chunk
engine first runs (the compiled one-stream engine has its own,
:mod:`mtlfalsify.online.compiled_kernels`).
"""

from __future__ import annotations

from numba import njit

#: The kernels' array type: 2-D float64 of any layout (views, column-major batches).
_ROWS = "float64[:, :]"


@njit(inline="always")
def _pick(a, b, is_min):  # pragma: no cover
    """``min(a, b)`` or ``max(a, b)`` (compiled into the kernels)."""
    if is_min:
        return a if a <= b else b
    return a if a >= b else b


@njit(inline="always")
def _compose(p1, q1, p2, q2):  # pragma: no cover
    """The clamp composition ``(p1, q1) o (p2, q2) = (max(p1, min(q1, p2)), min(q1, q2))``."""
    low = q1 if q1 <= p2 else p2
    return (p1 if p1 >= low else low), (q1 if q1 <= q2 else q2)


@njit(f"int64({_ROWS}, {_ROWS}, {_ROWS}, {_ROWS}, int64[:], boolean, {_ROWS})", cache=True)
def push_reduce(values, raw, prefix, suffix, counters, is_min, out):  # pragma: no cover
    """The streaming van Herk step of ``SlidingReduce``, for each column of ``values``.

    ``counters`` holds (pushed, has_previous); the completed windows go to ``out``'s first
    columns; returns their count. One row at a time (the rows share the block position).
    (Compiled: coverage cannot see inside.)
    """
    rows, count = values.shape[0], values.shape[1]
    length = raw.shape[1]
    start, started = counters[0] % length, counters[1]
    emitted = 0
    has_previous = started
    for r in range(rows):
        o, has_previous, emitted = start, started, 0
        run = prefix[r, o - 1] if o else 0.0
        for c in range(count):
            v = values[r, c]
            raw[r, o] = v
            run = _pick(run, v, is_min) if o else v
            prefix[r, o] = run
            if o == length - 1:  # a block is complete: its window, then its suffixes
                out[r, emitted] = run
                acc = v
                suffix[r, o] = acc
                for j in range(o - 1, -1, -1):
                    acc = _pick(raw[r, j], acc, is_min)
                    suffix[r, j] = acc
                emitted += 1
                has_previous = 1
                o = 0
            else:
                if has_previous:  # suffix of the previous block from o + 1, prefix to o
                    out[r, emitted] = _pick(suffix[r, o + 1], run, is_min)
                    emitted += 1
                o += 1
    counters[0] += count
    counters[1] = has_previous
    return emitted


@njit(f"int64({', '.join([_ROWS] * 8)}, int64[:], {_ROWS})", cache=True)
def push_until(  # pragma: no cover
    psi, phi, raw_p, raw_q, pre_p, pre_q, suf_p, suf_q, counters, out
):
    """The streaming step of ``SlidingUntil``: :func:`push_reduce` with clamps.

    A window's value is the P part of its clamp composition (:func:`_compose`).
    (Compiled: coverage cannot see inside.)
    """
    rows, count = psi.shape[0], psi.shape[1]
    length = raw_p.shape[1]
    start, started = counters[0] % length, counters[1]
    emitted = 0
    has_previous = started
    for r in range(rows):
        o, has_previous, emitted = start, started, 0
        run_p = pre_p[r, o - 1] if o else 0.0
        run_q = pre_q[r, o - 1] if o else 0.0
        for c in range(count):
            p, q = psi[r, c], phi[r, c]
            raw_p[r, o], raw_q[r, o] = p, q
            if o:
                run_p, run_q = _compose(run_p, run_q, p, q)
            else:
                run_p, run_q = p, q
            pre_p[r, o], pre_q[r, o] = run_p, run_q
            if o == length - 1:
                out[r, emitted] = run_p
                acc_p, acc_q = p, q
                suf_p[r, o], suf_q[r, o] = acc_p, acc_q
                for j in range(o - 1, -1, -1):  # raw_j o acc
                    acc_p, acc_q = _compose(raw_p[r, j], raw_q[r, j], acc_p, acc_q)
                    suf_p[r, j], suf_q[r, j] = acc_p, acc_q
                emitted += 1
                has_previous = 1
                o = 0
            else:
                if has_previous:
                    out[r, emitted] = _compose(suf_p[r, o + 1], suf_q[r, o + 1], run_p, run_q)[0]
                    emitted += 1
                o += 1
    counters[0] += count
    counters[1] = has_previous
    return emitted


@njit("boolean(float64[:], int64, int64, int64, float64, float64, boolean)", cache=True)
def uniform_windows(times, count, k, m, c_lo, c_hi, check_lo):  # pragma: no cover
    """Whether the window of each of the first ``count`` samples is ``[i + k, i + m]``.

    The exact comparisons of the window rule (:mod:`mtlfalsify.semantics.windows`): sample j
    is in the future window of i iff ``t_i + c_lo <= t_j <= t_i + c_hi`` (and ``j >= i``),
    checked at the window's ends and just outside them; the same float64 sums as the
    vectorised check, one pass, no temporaries. ``check_lo``: whether the lower end needs a
    check at all (``k = 0`` with ``c_lo <= 0`` always holds).
    """
    for i in range(count):
        at = times[i]
        upper = at + c_hi
        if not (times[i + m] <= upper and times[i + m + 1] > upper):
            return False
        lower = at + c_lo
        if check_lo and not times[i + k] >= lower:
            return False
        if k and not times[i + k - 1] < lower:
            return False
    return True
