"""Until and since in O(n) (uniform windows) or O(n log w) (general windows).

Definitions (issue 2, paper eq. (4)); for the window ``W_i = [lo_i, hi_i]`` of sample i:

    strict      (phi U psi)_i = max_{j in W_i} min(psi_j, min_{i <  k <  j} phi_k)
    non-strict  (phi U psi)_i = max_{j in W_i} min(psi_j, min_{i <= k <  j} phi_k)
    inclusive   (phi U psi)_i = max_{j in W_i} min(psi_j, min_{i <= k <= j} phi_k)

with ``min {} = +inf`` and ``max {} = -inf``. The algorithm adapts Donze, Ferrere and Maler
("Efficient Robust Monitoring for STL", CAV 2013) to discrete time:

1. *Reduction to one kernel.* Inclusive is non-strict with ``psi' = min(psi, phi)`` (the plan
   rewrites it so: :func:`mtlfalsify.semantics.plan.lower`; :func:`until_signal` takes
   ``strict``). With
   ``l_i = lo_i`` (non-strict) or ``l_i = max(lo_i, i + 1)`` (strict, whose j = i term is
   ``psi_i`` alone), the phi-minimum splits at ``l_i``, and since ``max_j min(A, X_j) =
   min(A, max_j X_j)``:

       (phi U psi)_i = max(psi_i if strict and lo_i = i,  min(A_i, RU(l_i, hi_i)))
       A_i = min_{s_i <= k < l_i} phi_k  (s_i = i + 1 strict, i otherwise: a window min)
       RU(l, r) = max_{l <= j <= r} min(psi_j, min_{l <= k < j} phi_k).

2. *RU is a composition of clamps.* With ``f_j(x) = max(psi_j, min(phi_j, x))``,
   ``RU(l, r) = (f_l o f_{l+1} o ... o f_r)(-inf)``. Clamps ``x -> max(P, min(Q, x))`` are
   closed under composition:
   ``(P1, Q1) o (P2, Q2) = (max(P1, min(Q1, P2)), min(Q1, Q2))``, an associative operation
   on pairs that uses only min/max of the inputs, so every result is one of the input floats
   and the fast engine equals the reference exactly.
3. *Range compositions.* Uniform windows have constant length L: padded with the identity
   ``(-inf, +inf)`` at the end, every window is a suffix of one block of size L composed
   with a prefix of the next (van Herk/Gil-Werman for an associative, non-commutative
   operation), O(n). Unbounded windows are suffix compositions (a blocked scan, O(n)).
   General windows use binary lifting over power-of-two compositions, O(n log w).

Within-block scans run a Python loop over the L offsets of a block, each step vectorised over
all blocks (and batch rows): O(n) work plus O(L) interpreter steps -- never a loop over
samples. Windows longer than ``_LOOPED_WINDOW`` store blocks as rows instead and use
accumulates and the blocked scan (O(sqrt L) steps). Since is until on the time-reversed
trace (see :mod:`mtlfalsify.semantics.windows`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.semantics.windows import Windows, window_reduce

FloatArray = NDArray[np.float64]

INF = math.inf


def until_signal(phi: FloatArray, psi: FloatArray, windows: Windows, strict: bool) -> FloatArray:
    """Robustness of ``phi U psi`` at every sample (see the module docstring), last axis.

    ``strict``: the strict variant, else the non-strict one (the inclusive one is non-strict
    with ``psi & phi``, a rewrite of :func:`mtlfalsify.semantics.plan.lower`).
    """
    phi, psi = np.broadcast_arrays(np.asarray(phi, np.float64), np.asarray(psi, np.float64))
    n = windows.n
    if windows.offsets is not None:
        return _until_uniform(phi, psi, windows.offsets, n, strict)
    lo, hi = windows.bounds()
    index = np.arange(n)
    start = index + 1 if strict else index
    first = np.maximum(lo, start)
    before = window_reduce(phi, Windows(n, None, start, first - 1), np.minimum)
    ranged = _range_until(phi, psi, first, hi)
    out = np.minimum(before, ranged)
    if strict:
        out = np.maximum(out, np.where((lo == index) & (hi >= index), psi, -INF))
    return out


def _until_uniform(
    phi: FloatArray, psi: FloatArray, offsets: tuple[int, int | None], n: int, strict: bool
) -> FloatArray:
    """The uniform case: ``W_i = [i + k, min(i + m, n - 1)]``."""
    k, m = offsets
    first = max(k, 1) if strict else k
    with_psi = strict and k == 0  # the j = i term: psi_i alone
    out = np.empty(phi.shape)
    if first < n and (m is None or first <= m):
        p, q = psi[..., first:], phi[..., first:]
        ranged = _suffix_until(p, q) if m is None else _sliding_until(p, q, m - first + 1)
        if first > (1 if strict else 0):  # A_i = min phi over [i + s, i + first - 1]
            lead = 1 if strict else 0
            before = window_reduce(phi, Windows(n, (lead, first - 1)), np.minimum)
            np.minimum(before[..., : n - first], ranged, out=ranged)
        if with_psi:
            np.maximum(ranged, psi[..., : n - first], out=out[..., : n - first])
        else:
            out[..., : n - first] = ranged
        out[..., n - first :] = psi[..., n - first :] if with_psi else -INF
    else:
        out[...] = psi if with_psi else -INF
    return out


# --------------------------------------------------------------------------- kernels


def _blocks(values: FloatArray, length: int, fill: float, total: int) -> FloatArray:
    """Pad the last axis with ``fill`` to ``total`` and cut it into blocks of ``length``.

    Returns a contiguous ``(length, rows)`` array (offset within a block first), so that a
    scan over the offsets touches contiguous memory at every step.
    """
    rows = values.reshape(-1, values.shape[-1])
    count, n = total // length, values.shape[-1]
    blocks = np.empty((length, rows.shape[0], count))
    cube = blocks.transpose(1, 2, 0)  # (rows, block, offset) view: one strided copy, no pad
    full = n // length
    cube[:, :full, :] = rows[:, : full * length].reshape(rows.shape[0], full, length)
    if full < count:
        cube[:, full, : n - full * length] = rows[:, full * length :]
        cube[:, full, n - full * length :] = fill
        cube[:, full + 1 :, :] = fill
    return blocks.reshape(length, -1)


def _padded(values: FloatArray, fill: float, total: int) -> FloatArray:
    """``values`` extended with ``fill`` along the last axis to length ``total``."""
    pad = np.full((*values.shape[:-1], total - values.shape[-1]), fill)
    return np.concatenate([values, pad], axis=-1)


def _unblock(blocks: FloatArray, shape: tuple[int, ...], total: int) -> FloatArray:
    """Inverse of :func:`_blocks`: back to ``(*shape[:-1], total)``."""
    length = blocks.shape[0]
    cube = blocks.reshape(length, -1, total // length).transpose(1, 2, 0)
    return cube.reshape(*shape[:-1], total)


def _scan_suffix_blocks(p: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Suffix compositions within blocks (axis 0): ``(P, Q)_k = f_k o (P, Q)_{k+1}``."""
    big_p, big_q = np.empty_like(p), np.empty_like(q)
    big_p[-1], big_q[-1] = p[-1], q[-1]
    for k in range(p.shape[0] - 2, -1, -1):
        np.minimum(q[k], big_p[k + 1], out=big_p[k])
        np.maximum(p[k], big_p[k], out=big_p[k])
        np.minimum(q[k], big_q[k + 1], out=big_q[k])
    return big_p, big_q


def _scan_prefix_blocks(p: FloatArray, q: FloatArray) -> FloatArray:
    """P-part of prefix compositions within blocks (axis 0): ``f_0 o ... o f_r``.

    ``(P, Q)_{r} = (P, Q)_{r-1} o f_r`` gives ``P_r = max(P_{r-1}, min(Q_{r-1}, p_r))``.
    """
    big_p = np.empty_like(p)
    big_p[0] = p[0]
    running_q = q[0].copy()
    for r in range(1, p.shape[0]):
        np.minimum(running_q, p[r], out=big_p[r])
        np.maximum(big_p[r - 1], big_p[r], out=big_p[r])
        np.minimum(running_q, q[r], out=running_q)
    return big_p


#: Longest window (in samples) whose within-block scans loop over the block offsets; longer
#: windows use accumulates and the blocked scan, so interpreter steps stay O(sqrt(w)).
_LOOPED_WINDOW = 4096  # measured crossover at n = 10^6


def _sliding_until(p: FloatArray, q: FloatArray, length: int) -> FloatArray:
    """``RU(i, min(i + length - 1, n - 1))`` for every i (van Herk/Gil-Werman).

    Sample i = offset k of block c (blocks of ``length``): its window is the suffix of block
    c from k composed with the prefix of block c + 1 up to offset k - 1 (k = 0: block c).
    """
    n = p.shape[-1]
    total = -(-(n + length - 1) // length) * length
    if length <= _LOOPED_WINDOW:
        # offsets first (contiguous rows of all blocks): one loop step per offset
        pb, qb = _blocks(p, length, -INF, total), _blocks(q, length, INF, total)
        suffix_p, suffix_q = _scan_suffix_blocks(pb, qb)
        prefix_p = _scan_prefix_blocks(pb, qb)
        tail, later = suffix_p[1:, :-1], prefix_p[:-1, 1:]
        np.minimum(suffix_q[1:, :-1], later, out=later)
        np.maximum(tail, later, out=tail)
        return _unblock(suffix_p, p.shape, total)[..., :n]
    # blocks as rows: suffix P by the blocked scan, suffix Q and prefix P by accumulates
    pb = _padded(p, -INF, total).reshape(-1, length)
    qb = _padded(q, INF, total).reshape(-1, length)
    suffix_p = _suffix_until(pb, qb)
    suffix_q = np.minimum.accumulate(qb[:, ::-1], axis=-1)[:, ::-1]
    before = np.concatenate(  # min of q over the block start .. r - 1
        [np.full((pb.shape[0], 1), INF), np.minimum.accumulate(qb, axis=-1)[:, :-1]], axis=-1
    )
    prefix_p = np.maximum.accumulate(np.minimum(pb, before), axis=-1)
    tail, later = suffix_p[:-1, 1:], prefix_p[1:, :-1]
    np.minimum(suffix_q[:-1, 1:], later, out=later)
    np.maximum(tail, later, out=tail)
    return suffix_p.reshape(*p.shape[:-1], total)[..., :n]


def _suffix_until(p: FloatArray, q: FloatArray) -> FloatArray:
    """``RU(i, n - 1)`` for every i: a blocked suffix scan of clamp compositions, O(n)."""
    n = p.shape[-1]
    length = n if n <= 64 else math.isqrt(n)  # short rows: one block, one scan
    total = -(-n // length) * length
    pb, qb = _blocks(p, length, -INF, total), _blocks(q, length, INF, total)
    suffix_p, suffix_q = _scan_suffix_blocks(pb, qb)
    shape = p.shape
    block_p = suffix_p[0].reshape(*shape[:-1], -1)  # composition of each whole block
    block_q = suffix_q[0].reshape(*shape[:-1], -1)
    # RU from each block start to the end: the same scan, one level up
    carried = _suffix_until(block_p, block_q) if block_p.shape[-1] > 1 else block_p
    later = np.concatenate([carried[..., 1:], np.full((*shape[:-1], 1), -INF)], axis=-1)
    later_b = np.broadcast_to(later.reshape(1, -1), suffix_p.shape)
    out = np.maximum(suffix_p, np.minimum(suffix_q, later_b))
    return _unblock(out, shape, total)[..., :n]


def _range_until(phi: FloatArray, psi: FloatArray, lo: NDArray[np.intp], hi: NDArray[np.intp]):
    """``RU(lo_i, hi_i)`` for arbitrary bounds by binary lifting, O(n log w)."""
    n = phi.shape[-1]
    lengths = np.maximum(hi - lo + 1, 0)
    longest = int(lengths.max()) if lengths.size else 0
    acc_p = np.full(phi.shape, -INF)
    if longest == 0:
        return acc_p
    acc_q = np.full(phi.shape, INF)
    levels = [(psi, phi)]
    span = 1
    while 2 * span <= longest:
        p, q = levels[-1]
        pad_p = np.concatenate([p[..., span:], np.full((*p.shape[:-1], span), -INF)], -1)
        pad_q = np.concatenate([q[..., span:], np.full((*q.shape[:-1], span), INF)], -1)
        levels.append((np.maximum(p, np.minimum(q, pad_p)), np.minimum(q, pad_q)))
        span *= 2
    position = lo.copy()
    for level in range(len(levels) - 1, -1, -1):
        take = (lengths >> level) & 1 == 1
        if not take.any():
            continue
        p, q = levels[level]
        at = np.minimum(position, n - 1)
        p_at, q_at = p[..., at], q[..., at]
        new_p = np.maximum(acc_p, np.minimum(acc_q, p_at))
        acc_p = np.where(take, new_p, acc_p)
        acc_q = np.where(take, np.minimum(acc_q, q_at), acc_q)
        position = position + np.where(take, 1 << level, 0)
    return acc_p
