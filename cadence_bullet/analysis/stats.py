"""Intervals and verdicts over seeds: how a difference between two settings is called.

A difference of two policies' means over their seeds gets a 95 % Welch t interval (unequal
variances, the Welch-Satterthwaite degrees of freedom rounded down, which widens it); the
verdict is 'held' where the interval lies wholly on the claimed side of zero, 'contradicted'
where it lies wholly on the other, and 'inconclusive' where it spans zero or one side has a
single seed (no spread measured).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042)
"""Student's t 0.975 quantile for 1..30 degrees of freedom (beyond: 1.96, the normal one)."""


def t975(df: float) -> float:
    """Student's t 0.975 quantile at ``df`` rounded down (at least 1)."""
    k = max(1, int(math.floor(df)))
    return _T975[k - 1] if k <= len(_T975) else 1.96


def welch_interval(a: Sequence[float], b: Sequence[float]) -> tuple[float, float] | None:
    """95 % interval of mean(a) - mean(b) (a, b: one value per seed), or None where either has
    fewer than two values."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return None
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    diff = float(a.mean() - b.mean())
    se = math.sqrt(va + vb)
    if se == 0.0:
        return diff, diff
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    half = t975(df) * se
    return diff - half, diff + half


def verdict(interval: tuple[float, float] | None, sign: int) -> str:
    """'held', 'contradicted' or 'inconclusive' for a claim that the difference has ``sign`` (+1, -1)."""
    if interval is None:
        return "inconclusive"
    lo, hi = sorted(v * sign for v in interval)
    if lo > 0:
        return "held"
    if hi < 0:
        return "contradicted"
    return "inconclusive"


def random_union(counts: Sequence[int], n: int, draws: int = 2000, seed: int = 0) -> np.ndarray:
    """Sizes of the union of ``len(counts)`` random subsets of ``n`` paths, of sizes ``counts``
    (each drawn uniformly, independently), over ``draws`` draws: shape (draws,).

    The null for "policies solve different paths": what their union would be if each solved as
    many paths as it does, chosen without regard to which paths the others solve."""
    rng = np.random.default_rng(seed)
    out = np.empty(draws, dtype=np.int64)
    for d in range(draws):
        hit = np.zeros(n, dtype=bool)
        for c in counts:
            hit[rng.choice(n, size=c, replace=False)] = True
        out[d] = hit.sum()
    return out
