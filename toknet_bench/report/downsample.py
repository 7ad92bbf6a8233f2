"""Downsampling of long traces for plotting without hiding extremes.

The series is cut into equal buckets of consecutive samples; each bucket keeps, in time
order, the sample of its minimum and the sample of its maximum. Spikes (a single step of
large error, a velocity excursion) therefore survive any reduction factor.
"""

from __future__ import annotations

import numpy as np


def minmax_indices(y: np.ndarray, buckets: int) -> np.ndarray:
    """Sorted indices into ``y`` keeping each bucket's min and max (NaN-aware).

    ``y`` of length ``n`` is split into ``buckets`` contiguous buckets; every bucket
    contributes the index of its smallest and of its largest finite value (a bucket with no
    finite value contributes its first index, so gaps stay gaps). The first and the last
    sample are always kept. When ``n <= 2 * buckets`` every index is returned.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    if buckets < 1:
        raise ValueError(f"buckets must be >= 1, got {buckets}")
    if n <= 2 * buckets:
        return np.arange(n)
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    finite = np.isfinite(y)
    lo = np.where(finite, y, np.inf)
    hi = np.where(finite, y, -np.inf)
    keep = [np.array([0, n - 1])]
    starts = edges[:-1]
    # reduceat gives per-bucket extremes; argmin/argmax positions found by a vectorized match
    bmin = np.minimum.reduceat(lo, starts)
    bmax = np.maximum.reduceat(hi, starts)
    bucket = np.repeat(np.arange(buckets), np.diff(edges))
    is_min = lo == bmin[bucket]
    is_max = hi == bmax[bucket]
    # first occurrence per bucket
    for mask in (is_min, is_max):
        idx = np.flatnonzero(mask)
        first = idx[np.r_[True, bucket[idx][1:] != bucket[idx][:-1]]]
        keep.append(first)
    empty = ~np.isfinite(bmin)
    keep.append(starts[empty])
    return np.unique(np.concatenate(keep))


def downsample(x: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x[idx], y[idx])`` with ``idx = minmax_indices(y, buckets)``."""
    idx = minmax_indices(y, buckets)
    return np.asarray(x)[idx], np.asarray(y)[idx]
