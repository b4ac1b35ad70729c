"""Temporal kernels on torch tensors: window min/max and until, exact or smoothed.

The exact kernels are the numpy engine's algorithms (:mod:`mtlfalsify.semantics.windows`,
:mod:`mtlfalsify.semantics.until`) on tensors: sliding min/max by doubling (uniform windows) or
a sparse table (general windows), suffix min/max by ``cummin``/``cummax``, and until as the
binary lifting of clamp compositions (the numpy engine's general-window path, used here for
every window). Each output is a min/max of input floats, so values equal the numpy engine
bit for bit, and autograd propagates the subgradient of the selected argument (``torch``'s
``minimum``/``maximum`` split it evenly between tied arguments).

Windows are computed by the numpy engine itself (:func:`~mtlfalsify.semantics.windows.
future_windows` on the time stamps, which are never differentiated), so both engines select
the same samples. Smooth kernels (:mod:`mtlfalsify.torch.smooth`) fold a window with an
associative operation over *disjoint* power-of-two blocks (:func:`range_fold`), so a soft
window minimum is exactly the soft minimum of the window's samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from mtlfalsify.semantics.windows import Windows

Tensor = torch.Tensor
Binary = Callable[[Tensor, Tensor], Tensor]

INF = math.inf


def _full_like(values: Tensor, shape_last: int, fill: float) -> Tensor:
    return torch.full(
        (*values.shape[:-1], shape_last), fill, dtype=values.dtype, device=values.device
    )


def _index(array: np.ndarray, device: torch.device) -> Tensor:
    return torch.as_tensor(np.asarray(array, dtype=np.int64), device=device)


# --------------------------------------------------------------------------- exact min / max


def window_reduce(values: Tensor, windows: Windows, minimum: bool) -> Tensor:
    """``out[..., i] = min`` (or max) of ``values[..., lo_i : hi_i + 1]``; the identity if empty.

    The robustness of ``G``/``F`` (paper eq. (4)); the same doubling / sparse-table algorithm
    as :func:`mtlfalsify.semantics.windows.window_reduce`.
    """
    identity = INF if minimum else -INF
    op = torch.minimum if minimum else torch.maximum
    n = windows.n
    if windows.offsets is not None:
        k, m = windows.offsets
        if k >= n or (m is not None and m < k):
            return torch.full_like(values, identity)
        shifted = values[..., k:]
        if m is None:
            reduced = _suffix(shifted, minimum)
        else:
            reduced = _sliding(shifted, m - k + 1, op, identity)
        if k == 0:
            return reduced
        return torch.cat([reduced, _full_like(values, k, identity)], dim=-1)
    lo, hi = windows.bounds()
    return range_reduce(values, lo, hi, op, identity)


def _suffix(values: Tensor, minimum: bool) -> Tensor:
    flipped = values.flip(-1)
    scan = torch.cummin(flipped, dim=-1) if minimum else torch.cummax(flipped, dim=-1)
    return scan.values.flip(-1)


def _sliding(values: Tensor, length: int, op: Binary, identity: float) -> Tensor:
    n = values.shape[-1]
    level = torch.cat([values, _full_like(values, length - 1, identity)], dim=-1)
    span = 1
    while 2 * span <= length:
        level = op(level[..., :-span], level[..., span:])
        span *= 2
    return op(level[..., :n], level[..., length - span : length - span + n])


def range_reduce(
    values: Tensor, lo: np.ndarray, hi: np.ndarray, op: Binary, identity: float
) -> Tensor:
    """Sparse table: the min of two overlapping power-of-two blocks per window."""
    n = values.shape[-1]
    lengths = hi - lo + 1
    longest = int(lengths.max()) if lengths.size else 0
    if longest <= 0:
        return torch.full_like(values, identity)
    table = [values]
    span = 1
    for _ in range(1, longest.bit_length()):
        previous = table[-1]
        head = op(previous[..., : n - span], previous[..., span:])
        table.append(torch.cat([head, previous[..., n - span :]], dim=-1))
        span *= 2
    stacked = torch.stack(table, dim=-2)  # (..., levels, n)
    safe = np.maximum(lengths, 1)
    level_of = np.floor(np.log2(safe)).astype(np.int64)
    level_of -= (1 << level_of) > safe
    level_of += (1 << (level_of + 1)) <= safe
    start = np.minimum(lo, n - 1)
    second = np.clip(hi - (1 << level_of) + 1, 0, n - 1)
    device = values.device
    levels = _index(level_of, device)
    first_part = stacked[..., levels, _index(start, device)]
    out = op(first_part, stacked[..., levels, _index(second, device)])
    empty = _index(np.flatnonzero(lengths <= 0), device)
    if empty.numel():
        out = out.index_fill(-1, empty, identity)
    return out


# --------------------------------------------------------------------------- generic folds


def range_fold(
    values: Tensor, lo: np.ndarray, hi: np.ndarray, op: Binary, identity: float
) -> tuple[Tensor, int]:
    """Fold ``op`` over ``values[..., lo_i : hi_i + 1]`` by disjoint binary lifting.

    ``op`` must be associative (it need not be idempotent: every sample enters once).
    Returns the folded tensor and the number of ``op`` applications on the longest path from
    an input to an output (for error bounds of smooth operations).
    """
    n = values.shape[-1]
    lengths = np.maximum(hi - lo + 1, 0)
    longest = int(lengths.max()) if lengths.size else 0
    acc = torch.full_like(values, identity)
    if longest == 0:
        return acc, 0
    levels = [values]
    span = 1
    while 2 * span <= longest:
        p = levels[-1]
        levels.append(op(p, torch.cat([p[..., span:], _full_like(p, span, identity)], dim=-1)))
        span *= 2
    position = lo.astype(np.int64).copy()
    depth = 0
    for level in range(len(levels) - 1, -1, -1):
        take = (lengths >> level) & 1 == 1
        if not take.any():
            continue
        at = _index(np.minimum(position, n - 1), values.device)
        chosen = torch.as_tensor(take, device=values.device)
        acc = torch.where(chosen, op(acc, levels[level][..., at]), acc)
        position = position + np.where(take, 1 << level, 0)
        depth = max(depth, level) + 1
    return acc, depth


def until(
    phi: Tensor,
    psi: Tensor,
    windows: Windows,
    strict: bool,
    smin: Binary,
    smax: Binary,
    window_min: Callable[[Tensor, np.ndarray, np.ndarray], tuple[Tensor, float]],
) -> tuple[Tensor, int, float]:
    """Robustness of ``phi U psi``, strict or non-strict (:mod:`mtlfalsify.semantics.until`).

    The inclusive variant is non-strict with ``psi & phi``: the plan rewrites it
    (:func:`mtlfalsify.semantics.plan.lower`).

    With the exact ``smin``/``smax`` (``torch.minimum``/``maximum``) this is the numpy
    engine's general-window algorithm: ``min(A_i, RU(l_i, hi_i))`` plus the strict ``j = i``
    term, RU by binary lifting of clamp compositions. ``window_min(values, lo, hi)`` returns a
    window minimum and its error bound.

    Returns:
        ``(signal, depth, window_bound)``: the number of binary ``smin``/``smax`` on the
        longest path from an input to an output, and the error bound of the window minimum
        ``A_i`` (both 0-cost for the exact operations).
    """
    phi, psi = torch.broadcast_tensors(phi, psi)
    depth = 0
    n = windows.n
    lo, hi = windows.bounds()
    index = np.arange(n)
    start = index + 1 if strict else index
    first = np.maximum(lo, start)
    before, before_bound = window_min(phi, start, first - 1)
    ranged, ranged_depth = _range_until(phi, psi, first, hi, smin, smax)
    out = smin(before, ranged)
    depth += ranged_depth + 1
    if strict:
        own = torch.as_tensor((lo == index) & (hi >= index), device=phi.device)
        out = smax(out, torch.where(own, psi, torch.full_like(psi, -INF)))
        depth += 1
    return out, depth, before_bound


def _range_until(
    phi: Tensor, psi: Tensor, lo: np.ndarray, hi: np.ndarray, smin: Binary, smax: Binary
) -> tuple[Tensor, int]:
    """``RU(lo_i, hi_i)`` by binary lifting (:func:`mtlfalsify.semantics.until._range_until`)."""
    n = phi.shape[-1]
    lengths = np.maximum(hi - lo + 1, 0)
    longest = int(lengths.max()) if lengths.size else 0
    acc_p = torch.full_like(phi, -INF)
    if longest == 0:
        return acc_p, 0
    acc_q = torch.full_like(phi, INF)
    levels = [(psi, phi)]
    depths = [(0, 0)]
    span = 1
    while 2 * span <= longest:
        p, q = levels[-1]
        dp, dq = depths[-1]
        pad_p = torch.cat([p[..., span:], _full_like(p, span, -INF)], dim=-1)
        pad_q = torch.cat([q[..., span:], _full_like(q, span, INF)], dim=-1)
        levels.append((smax(p, smin(q, pad_p)), smin(q, pad_q)))
        depths.append((max(dp, max(dq, dp) + 1) + 1, dq + 1))
        span *= 2
    position = lo.astype(np.int64).copy()
    acc_dp = acc_dq = 0
    for level in range(len(levels) - 1, -1, -1):
        take = (lengths >> level) & 1 == 1
        if not take.any():
            continue
        p, q = levels[level]
        dp, dq = depths[level]
        at = _index(np.minimum(position, n - 1), phi.device)
        chosen = torch.as_tensor(take, device=phi.device)
        p_at, q_at = p[..., at], q[..., at]
        new_p = smax(acc_p, smin(acc_q, p_at))
        acc_q = torch.where(chosen, smin(acc_q, q_at), acc_q)
        acc_p = torch.where(chosen, new_p, acc_p)
        acc_dp = max(acc_dp, max(acc_dq, dp) + 1) + 1
        acc_dq = max(acc_dq, dq) + 1
        position = position + np.where(take, 1 << level, 0)
    return acc_p, acc_dp
