"""The IQM and its stratified bootstrap interval agree with independent computations (scipy)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from eor_envs.leaderboard import iqm, stratified_bootstrap_ci

scipy_stats = pytest.importorskip("scipy.stats")


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 12, 30, 101])
def test_iqm_is_scipy_trim_mean(n):
    x = np.random.default_rng(n).normal(50, 20, size=n)
    assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25), abs=1e-12)


def test_iqm_along_an_axis():
    x = np.random.default_rng(0).normal(size=(6, 9))
    np.testing.assert_allclose(iqm(x, axis=1), scipy_stats.trim_mean(x, 0.25, axis=1), atol=1e-12)
    np.testing.assert_allclose(iqm(x, axis=0), scipy_stats.trim_mean(x, 0.25, axis=0), atol=1e-12)


def test_iqm_discards_the_outer_quartiles():
    assert iqm([0.0, 10.0, 20.0, 1000.0]) == pytest.approx(15.0)


def _groups(seed=0):
    rng = np.random.default_rng(seed)  # three tasks with different seed counts and spreads
    return [rng.normal(80, 5, size=6), rng.normal(40, 15, size=5), rng.normal(100, 2, size=8)]


def test_bootstrap_ci_agrees_with_scipy_bootstrap():
    """scipy.stats.bootstrap resamples each sample independently: a stratified bootstrap over tasks."""
    groups = _groups()
    lo, hi = stratified_bootstrap_ci(groups, reps=20_000, seed=1)

    def statistic(*samples, axis=-1):
        return scipy_stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)

    ref = scipy_stats.bootstrap(groups, statistic, n_resamples=20_000, confidence_level=0.95,
                                method="percentile", vectorized=True, paired=False,
                                random_state=np.random.default_rng(2)).confidence_interval
    width = ref.high - ref.low
    assert width > 1.0  # a real interval, so the comparison below means something
    assert lo == pytest.approx(ref.low, abs=0.05 * width) and hi == pytest.approx(ref.high, abs=0.05 * width)
    assert lo < iqm(np.concatenate(groups)) < hi


def test_bootstrap_ci_agrees_with_a_hand_loop():
    groups = _groups(3)
    lo, hi = stratified_bootstrap_ci(groups, reps=20_000, seed=0)
    rnd = random.Random(7)
    lists = [[float(x) for x in g] for g in groups]
    n = sum(map(len, lists))
    cut = n // 4
    stats = []
    for _ in range(5_000):  # plain Python: resample each task's runs, IQM of the pooled sample
        sample = sorted(x for g in lists for x in rnd.choices(g, k=len(g)))
        stats.append(sum(sample[cut:n - cut]) / (n - 2 * cut))
    ref_lo, ref_hi = np.percentile(stats, [2.5, 97.5])
    width = ref_hi - ref_lo
    assert lo == pytest.approx(ref_lo, abs=0.08 * width) and hi == pytest.approx(ref_hi, abs=0.08 * width)


def test_bootstrap_is_deterministic_and_stratified():
    groups = _groups()
    assert stratified_bootstrap_ci(groups) == stratified_bootstrap_ci(groups)
    # One run per task: every resample is the original data, so the interval collapses to the IQM.
    single = [np.array([3.0]), np.array([7.0]), np.array([5.0])]
    lo, hi = stratified_bootstrap_ci(single)
    assert lo == pytest.approx(5.0) and hi == pytest.approx(5.0)
