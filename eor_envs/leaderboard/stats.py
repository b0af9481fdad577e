"""Aggregate statistics of a track: the interquartile mean and its stratified bootstrap interval
(Agarwal et al., 2021, "Deep RL at the edge of the statistical precipice"; as in rliable)."""

from __future__ import annotations

import numpy as np

BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0  # fixed, so that leaderboard.md is byte-identical for the same submissions


def iqm(x, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the sorted scores with int(n/4) cut from each end (as trim_mean)."""
    x = np.sort(np.asarray(x, dtype=np.float64), axis=axis)
    n = x.shape[axis]
    cut = int(0.25 * n)
    return np.take(x, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def stratified_bootstrap_ci(groups: list[np.ndarray], reps: int = BOOTSTRAP_REPS, confidence: float = 0.95,
                            seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile CI of the IQM of all scores, resampling the runs of each group (task) separately."""
    rng = np.random.default_rng(seed)
    resampled = [np.asarray(g)[rng.integers(0, len(g), size=(reps, len(g)))] for g in groups]
    stats = iqm(np.concatenate(resampled, axis=1), axis=1)
    tail = 50.0 * (1.0 - confidence)
    lo, hi = np.percentile(stats, [tail, 100.0 - tail])
    return float(lo), float(hi)


