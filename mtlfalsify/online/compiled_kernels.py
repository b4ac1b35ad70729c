"""The kernels of :mod:`mtlfalsify.online.compiled` (numba): one pass of every node.

:func:`step_kernel` takes one sample, :func:`chunk_kernel` a chunk; both run
:func:`_advance`, the node rules of :mod:`mtlfalsify.online.fast` over the rings described in
:mod:`mtlfalsify.online.compiled` (whose constants name the table columns). Compiled once
each, with fixed signatures, when this module is first imported -- only when a compiled
one-stream engine first runs -- and cached on disk by numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from mtlfalsify.online.compiled import (
    AND,
    AUX,
    BACK,
    C_HI,
    C_LO,
    CHILD_A,
    CHILD_B,
    CLOSED,
    DONE,
    FRONT,
    HEAD,
    IFF,
    IMPLIES,
    KIND,
    LEFT,
    LEFT_MINUS_RIGHT,
    MASK,
    NOT,
    NUM_A,
    NUM_B,
    OR,
    PLAIN,
    PREV,
    Q_HI,
    Q_LO,
    RIGHT_MINUS_LEFT,
    ROOT,
    ROW,
    SIG_A,
    SIG_B,
    SPAN,
    STRICT,
    TAIL,
    TOTAL,
    TOTAL_P,
    TOTAL_Q,
    UNTIL,
    WEDGE,
    WINDOW,
    N,
)

INF = math.inf


@njit(inline="always")
def _min(a, b):  # pragma: no cover - compiled
    """Python's ``min(a, b)``: ``b`` only if strictly smaller."""
    return b if b < a else a


@njit(inline="always")
def _max(a, b):  # pragma: no cover - compiled
    """Python's ``max(a, b)``: ``b`` only if strictly larger."""
    return b if b > a else a


@njit(inline="always")
def _window(rings, wedges, wedge, state, params, k, n, mask, closed, last):  # pragma: no cover
    """Future ``G``/``F``: fast.py's ``_Window`` rule, with a monotone wedge.

    Unbounded (``c_hi`` infinite), no sample is past a window before the end of the stream:
    every value is final at the end, as offline truncates the windows there.
    """
    own, child = state[k, ROW], state[state[k, CHILD_A], ROW]  # (rows, not views: no refcounts)
    child_done = state[state[k, CHILD_A], DONE]
    c_lo, c_hi = params[k, C_LO], params[k, C_HI]
    is_min = state[k, AUX] == 1
    i, q_lo, q_hi = state[k, DONE], state[k, Q_LO], state[k, Q_HI]
    head, tail = state[k, HEAD], state[k, TAIL]
    while i < n:
        at = rings[0, i & mask]
        bound = at + c_hi
        if not (closed or last > bound):  # no sample past the window yet
            break
        while q_hi < child_done and rings[0, q_hi & mask] <= bound:  # j <= hi_i enters
            value = rings[child, q_hi & mask]
            if is_min:
                while (
                    tail > head
                    and not rings[child, wedges[wedge, (tail - 1) & mask] & mask] < value
                ):
                    tail -= 1
            else:
                while (
                    tail > head
                    and not rings[child, wedges[wedge, (tail - 1) & mask] & mask] > value
                ):
                    tail -= 1
            wedges[wedge, tail & mask] = q_hi
            tail += 1
            q_hi += 1
        if not closed and q_hi == child_done and (q_hi == n or not rings[0, q_hi & mask] > bound):
            break  # the window's last value is not final yet
        lower = at + c_lo
        if lower < at:
            lower = at
        while q_lo < q_hi and rings[0, q_lo & mask] < lower:  # j < lo_i leaves
            q_lo += 1
        while tail > head and wedges[wedge, head & mask] < q_lo:
            head += 1
        if tail > head:
            rings[own, i & mask] = rings[child, wedges[wedge, head & mask] & mask]
        else:
            rings[own, i & mask] = INF if is_min else -INF
        i += 1
    state[k, DONE], state[k, Q_LO], state[k, Q_HI] = i, q_lo, q_hi
    state[k, HEAD], state[k, TAIL] = head, tail


@njit(inline="always")
def _shift(rings, state, k, n, mask, closed):  # pragma: no cover - compiled
    """``prev``/``next``: fast.py's ``_Previous``/``_Next`` rules.

    ``prev`` at i is final once sample i has arrived and the operand's value at i - 1 is
    final (``+inf`` at sample 0); ``next`` at i once the operand's value at i + 1 is final,
    or, at the last sample, once the stream has ended (``+inf``).
    """
    own, child = state[k, ROW], state[state[k, CHILD_A], ROW]
    child_done = state[state[k, CHILD_A], DONE]
    i = state[k, DONE]
    if state[k, KIND] == PREV:
        while i < n and i <= child_done:
            rings[own, i & mask] = INF if i == 0 else rings[child, (i - 1) & mask]
            i += 1
    else:
        while i + 1 < child_done:
            rings[own, i & mask] = rings[child, (i + 1) & mask]
            i += 1
        if closed and i + 1 == child_done == n:
            rings[own, i & mask] = INF
            i += 1
    state[k, DONE] = i


@njit(inline="always")
def _until(rings, state, params, k, n, mask, closed, last):  # pragma: no cover
    """Bounded ``phi U[0, b] psi``: fast.py's ``_Until`` rule (two stacks of clamps).

    The front stack (rows ``ROW + 1``, ``ROW + 2``: P, Q) holds suffix compositions of the
    older clamps, the back stack (``ROW + 3``, ``ROW + 4``) the newer clamps and their
    running composition (``params[k, TOTAL_P/Q]``, valid iff ``state[k, TOTAL]``).
    """
    own = state[k, ROW]  # (rows, not views: no refcounts)
    front_p, front_q, back_p, back_q = own + 1, own + 2, own + 3, own + 4
    a, b = state[k, CHILD_A], state[k, CHILD_B]
    phis, psis = state[a, ROW], state[b, ROW]
    child_done = min(state[a, DONE], state[b, DONE])
    c_hi = params[k, C_HI]
    strict = state[k, AUX] == STRICT  # (the plan has rewritten inclusive to non-strict)
    i, q_lo, q_hi = state[k, DONE], state[k, Q_LO], state[k, Q_HI]
    fronts, backs, has_total = state[k, FRONT], state[k, BACK], state[k, TOTAL]
    total_p, total_q = params[k, TOTAL_P], params[k, TOTAL_Q]
    while i < n:
        at = rings[0, i & mask]
        bound = at + c_hi
        if not last > bound:
            break
        while q_hi < child_done and rings[0, q_hi & mask] <= bound:
            phi, psi = rings[phis, q_hi & mask], rings[psis, q_hi & mask]
            rings[back_p, backs], rings[back_q, backs] = psi, phi
            backs += 1
            if has_total:  # total o clamp
                total_p, total_q = _max(total_p, _min(total_q, psi)), _min(total_q, phi)
            else:
                total_p, total_q, has_total = psi, phi, 1
            q_hi += 1
        if not closed and q_hi == child_done and (q_hi == n or not rings[0, q_hi & mask] > bound):
            break
        first = i + 1 if strict else i
        while q_lo < first:  # (q_lo < q_hi: the window holds i)
            if not fronts:  # the back stack's suffix compositions become the front
                acc_p, acc_q = 0.0, 0.0
                for j in range(backs - 1, -1, -1):
                    p, q = rings[back_p, j], rings[back_q, j]
                    if j == backs - 1:
                        acc_p, acc_q = p, q
                    else:  # clamp o acc
                        acc_p, acc_q = _max(p, _min(q, acc_p)), _min(q, acc_q)
                    rings[front_p, fronts], rings[front_q, fronts] = acc_p, acc_q
                    fronts += 1
                backs, has_total = 0, 0
            fronts -= 1
            q_lo += 1
        if fronts:
            head_p, head_q = rings[front_p, fronts - 1], rings[front_q, fronts - 1]
            value = _max(head_p, _min(head_q, total_p)) if has_total else head_p
        else:
            value = total_p if has_total else -INF
        rings[own, i & mask] = _max(value, rings[psis, i & mask]) if strict else value
        i += 1
    state[k, DONE], state[k, Q_LO], state[k, Q_HI] = i, q_lo, q_hi
    state[k, FRONT], state[k, BACK], state[k, TOTAL] = fronts, backs, has_total
    params[k, TOTAL_P], params[k, TOTAL_Q] = total_p, total_q


# (last: compiled at import, after the functions they inline)
@njit(inline="always")
def _advance(rings, wedges, state, params, times, values):  # pragma: no cover
    """Take samples (or end the stream), then step every node once, as far as they allow.

    ``times`` and ``values`` (one row per signal) are the samples; with ``state[0, CLOSED]``
    the stream ends instead (windows truncate at the last sample).
    Stepping after a whole chunk finalises what stepping after each of its samples would
    (finality only grows with the samples, and a final value is fixed by its window), so a
    chunk is one pass per node. Returns the number of new root values (at absolute indices
    ``[done, done + count)`` of the root's ring), or -1 without any change when the samples
    would overwrite a ring entry still read; ``state[0, SPAN]`` then says how many entries
    the rings must hold (the caller grows them and calls again).
    """
    n, closed, mask, count = state[0, N], state[0, CLOSED], state[0, MASK], state[0, ROOT]
    size = 0 if closed else times.size
    if not (closed or size):
        return 0
    if size:
        need = n
        for k in range(1, count + 1):
            held = state[k, DONE]
            if state[k, KIND] in (WINDOW, UNTIL):
                held = min(held, state[k, Q_LO])
            elif state[k, KIND] == PREV:  # (it reads the operand one sample back)
                held = max(held - 1, 0)
            need = min(need, held)
        if n + size - need >= mask:  # (the indices [need, n + size) must not collide)
            state[0, SPAN] = n + size - need
            return -1
        for c in range(size):
            rings[0, (n + c) & mask] = times[c]
        n += size
        state[0, N] = n
    last = INF if closed else times[size - 1]
    root_before = state[count, DONE]
    for k in range(1, count + 1):
        kind = state[k, KIND]
        own = state[k, ROW]  # (rows, not views: no reference counting in the loops)
        i = state[k, DONE]
        if kind == PLAIN:
            a, b = state[k, SIG_A], state[k, SIG_B]
            aux = state[k, AUX]
            for c in range(size):
                left = values[a, c] if a >= 0 else params[k, NUM_A]
                right = values[b, c] if b >= 0 else params[k, NUM_B]
                if aux == RIGHT_MINUS_LEFT:
                    value = right - left
                elif aux == LEFT_MINUS_RIGHT:
                    value = left - right
                elif aux == LEFT:
                    value = left
                else:
                    value = -abs(left - right)
                rings[own, (i + c) & mask] = value
            state[k, DONE] = i + size
        elif kind <= IFF:  # connectives: where the operands are final
            first = state[state[k, CHILD_A], ROW]
            a_done = state[state[k, CHILD_A], DONE]
            if kind == NOT:
                while i < a_done:
                    rings[own, i & mask] = -rings[first, i & mask]
                    i += 1
            else:
                second = state[state[k, CHILD_B], ROW]
                end = min(a_done, state[state[k, CHILD_B], DONE])
                while i < end:
                    left, right = rings[first, i & mask], rings[second, i & mask]
                    if kind == AND:
                        value = _min(left, right)
                    elif kind == OR:
                        value = _max(left, right)
                    elif kind == IMPLIES:
                        value = _max(-left, right)  # (fast.py: right if right > -left)
                    else:
                        value = _min(_max(-left, right), _max(-right, left))
                    rings[own, i & mask] = value
                    i += 1
            state[k, DONE] = i
        elif kind == WINDOW:
            _window(rings, wedges, state[k, WEDGE], state, params, k, n, mask, closed, last)
        elif kind == UNTIL:
            _until(rings, state, params, k, n, mask, closed, last)
        else:
            _shift(rings, state, k, n, mask, closed)
    return state[count, DONE] - root_before


@njit(
    types.int64(
        *[types.float64[:, ::1], types.int64[:, ::1], types.int64[:, ::1], types.float64[:, ::1]],
        types.Array(types.float64, 1, "A", readonly=True),  # (the caller's times, as given)
        types.float64[:, :],
    ),
    cache=True,
)
def chunk_kernel(rings, wedges, state, params, times, values):  # pragma: no cover
    """:func:`_advance` on a chunk (``values``: one row per signal)."""
    return _advance(rings, wedges, state, params, times, values)


@njit(
    "Tuple((int64, float64, float64))"
    "(float64[:, ::1], int64[:, ::1], int64[:, ::1], float64[:, ::1], float64)",
    cache=True,
)
def step_kernel(rings, wedges, state, params, time):  # pragma: no cover - compiled
    """:func:`chunk_kernel` on one sample, its signals in ``params[0]`` (compiled once).

    Returns the count of new root values (or -1), and the time and value of the first.
    """
    times = np.empty(1)
    times[0] = time
    new = chunk_kernel(rings, wedges, state, params, times, params[:1].T)
    if new <= 0:
        return new, 0.0, 0.0
    root = state[0, ROOT]
    first = (state[root, DONE] - new) & state[0, MASK]
    return new, rings[0, first], rings[state[root, ROW], first]


@njit(
    types.boolean(
        types.Array(types.float64, 1, "A", readonly=True), types.float64, types.float64[:, :]
    ),
    cache=True,
)
def valid_chunk(times, last, values):  # pragma: no cover - compiled
    """Whether a chunk passes the monitor's validation, in one pass.

    Times finite and strictly increasing after ``last``, every value finite; where this says
    no, the monitor's numpy validation names the first problem.
    """
    previous = last
    for c in range(times.size):
        if not times[c] > previous:  # (NaN, -inf, out of order)
            return False
        previous = times[c]
    if not previous < INF:
        return False
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            value = values[r, c]
            if value - value != 0.0:  # NaN or an infinity
                return False
    return True
