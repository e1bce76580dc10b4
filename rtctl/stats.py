"""Distribution statistics of per-tick timings (min / median / p99 / p99.9 / max + histogram)."""

from __future__ import annotations

import numpy as np

# log-spaced histogram edges: 100 ns .. 100 ms, 10 bins per decade, plus under/overflow
HIST_EDGES_NS = np.concatenate(([0.0], np.logspace(2, 8, 61), [np.inf]))


def distribution(values_ns: np.ndarray) -> dict[str, float]:
    """Summary of a sample of durations in ns, reported in µs."""
    v = np.asarray(values_ns, dtype=np.float64)
    if v.size == 0:
        return {"count": 0}
    q = np.percentile(v, [50.0, 99.0, 99.9])
    return {
        "count": int(v.size),
        "min_us": float(v.min()) / 1e3,
        "median_us": float(q[0]) / 1e3,
        "p99_us": float(q[1]) / 1e3,
        "p999_us": float(q[2]) / 1e3,
        "max_us": float(v.max()) / 1e3,
        "mean_us": float(v.mean()) / 1e3,
    }


def histogram(values_ns: np.ndarray) -> dict[str, list[float]]:
    """Counts in the fixed log-spaced bins (edges in µs; the last edge is inf)."""
    counts, _ = np.histogram(np.asarray(values_ns, dtype=np.float64), bins=HIST_EDGES_NS)
    return {"edges_us": [float(e) / 1e3 for e in HIST_EDGES_NS], "counts": counts.tolist()}


def worst(values_ns: np.ndarray, ticks: np.ndarray, n: int) -> list[dict[str, float]]:
    """The n largest values with their tick indices, largest first."""
    v = np.asarray(values_ns)
    if v.size == 0:
        return []
    n = min(n, v.size)
    idx = np.argpartition(v, -n)[-n:]
    idx = idx[np.argsort(v[idx])[::-1]]
    return [{"tick": int(ticks[i]), "us": float(v[i]) / 1e3} for i in idx]
