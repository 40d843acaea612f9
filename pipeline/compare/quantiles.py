"""``numpy.percentile`` / ``numpy.median`` of large float arrays, the same values, faster: selection by sampling.

numpy partitions the whole array for every call (and for the minimum and maximum as well). The
figures of a frame need a few order statistics of ~300k values each, so here each requested rank is
found by a sample of the array: the sorted sample brackets the rank's value between two sample
values, one pass over the array counts what lies below the bracket and collects what lies inside
(~1 % of the values), and that small band is sorted. When the bracket misses (a skewed sample), the
whole array is sorted instead; the result is exact either way. The interpolation between the two
neighbouring order statistics is numpy's own ("linear" method: the virtual index ``(n - 1) q``, then
``a + (b - a) t``, or ``b - (b - a)(1 - t)`` for ``t >= 0.5``), so the values are numpy's bit for bit.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["percentile", "median"]

_SMALL = 8192                 # below this many values numpy's own partition is as fast
_SAMPLE = 2048                # values sampled (a strided sample, sorted)
_BRACKET = 4.0                # bracket half-width in standard deviations of a sample rank


def percentile(values: ArrayLike, q: ArrayLike) -> np.ndarray:
    """``numpy.percentile(values, q)`` (linear interpolation) of a 1-D float64 array.

    Parameters
    ----------
    values : (N,) float64
        N >= 1.
    q : sequence of float
        Percentiles in [0, 100].

    Returns
    -------
    (len(q),) float64
    """
    a = np.asarray(values, dtype=np.float64)
    qs = np.true_divide(np.asarray(q, dtype=np.float64), 100)
    n = a.size
    if a.ndim != 1 or n < _SMALL or not np.isfinite(a).all():
        return np.percentile(a, np.asarray(q, dtype=np.float64))
    virtual = (n - 1) * qs                               # numpy's virtual index of the "linear" method
    previous = np.floor(virtual)
    nxt = previous + 1
    above = virtual >= n - 1
    previous[above], nxt[above] = n - 1, n - 1
    below = virtual < 0
    previous[below], nxt[below] = 0, 0
    prev_i, next_i = previous.astype(np.int64), nxt.astype(np.int64)
    stats = dict(zip(*_unique_ranks(a, np.concatenate([prev_i, next_i]))))
    lo = np.array([stats[k] for k in prev_i])
    hi = np.array([stats[k] for k in next_i])
    gamma = virtual - previous
    diff = hi - lo
    out = lo + diff * gamma
    return np.where(gamma >= 0.5, hi - diff * (1 - gamma), out)


def median(values: ArrayLike) -> float:
    """``numpy.median(values)`` of a 1-D float64 array (the mean of the two middle values for even N)."""
    a = np.asarray(values, dtype=np.float64)
    n = a.size
    if a.ndim != 1 or n < _SMALL or not np.isfinite(a).all():
        return float(np.median(a))
    k = n // 2
    if n % 2:
        return float(_unique_ranks(a, np.array([k]))[1][0])
    return float(np.mean(_unique_ranks(a, np.array([k - 1, k]))[1]))


def _unique_ranks(a: np.ndarray, ranks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sorted unique ranks and the values of those order statistics of ``a`` (0 = smallest)."""
    ks = np.unique(ranks)
    n = a.size
    sample = np.sort(a[::max(1, n // _SAMPLE)])
    m = sample.size
    out = np.empty(ks.size)
    i = 0
    while i < ks.size:
        if ks[i] in (0, n - 1):                  # the extremes need no bracket
            out[i] = a.min() if ks[i] == 0 else a.max()
            i += 1
            continue
        # Ranks close together share one band (e.g. the two neighbours of a virtual index).
        j = i
        while j + 1 < ks.size and ks[j + 1] - ks[i] <= n // m + 1 and ks[j + 1] != n - 1:
            j += 1
        p = (ks[i] + ks[j]) / 2 / (n - 1)
        spread = _BRACKET * math.sqrt(m * p * (1 - p)) + 2.0 + (ks[j] - ks[i]) / (n - 1) * (m - 1)
        centre = p * (m - 1)
        lo = sample[int(centre - spread)] if centre - spread >= 0 else -math.inf
        hi = sample[int(centre + spread) + 1] if centre + spread + 1 <= m - 1 else math.inf
        below, count = _bracket_counts(a, lo, hi)
        if not (below <= ks[i] and ks[j] < below + count):
            band, below = a, 0                   # the sample missed: select in everything (exact, slower)
        elif lo == hi:                           # every value of the band is lo (ties, e.g. zeros)
            out[i:j + 1] = lo
            i = j + 1
            continue
        else:
            band = _bracket_values(a, lo, hi, count)
        # numpy's partition (numba's is several times slower) for the ranks within the band.
        out[i:j + 1] = np.partition(band, ks[i:j + 1] - below)[ks[i:j + 1] - below]
        i = j + 1
    return ks, out


@numba.njit(cache=True, nogil=True)
def _bracket_counts(a, lo, hi):
    """How many values lie below ``lo`` and how many in ``[lo, hi]``."""
    below, count = 0, 0
    for t in range(a.shape[0]):                   # branch-free (vectorised): the tests are coin tosses
        x = a[t]
        below += np.int64(x < lo)
        count += np.int64(x >= lo) * np.int64(x <= hi)
    return below, count


@numba.njit(cache=True, nogil=True)
def _bracket_values(a, lo, hi, count):
    """The ``count`` values in ``[lo, hi]``."""
    band = np.empty(count + 1)
    c = 0
    for t in range(a.shape[0]):                   # branch-free: write always, advance when inside
        x = a[t]
        band[c] = x
        c += np.int64(x >= lo) * np.int64(x <= hi)
    return band[:count]
