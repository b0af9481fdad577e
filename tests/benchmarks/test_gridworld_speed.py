"""Grid-world throughput: the native batched vector env vs Gymnasium's sync vector path.

Run with `make bench` (or `pytest tests/benchmarks --benchmark-only`). Targets (issue 2): >= 30 M
env-steps/s for one vector step at N = 100,000 including edge-of-reach labels, and >= 1000x the
sync-vector path. The sync path is measured on 1,000 starts, since its cost per env-step does not
depend on N (one Python-level env per start) and 50,000 starts would take about a minute per round;
compare env-steps/s (`extra_info["env_steps_per_s"]` of each row, from its median).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import eor_envs  # noqa: F401

K = 10


def _record(benchmark, env_steps):
    stats = getattr(benchmark, "stats", None)
    if stats is not None and stats.stats.median > 0:  # absent under --benchmark-disable
        benchmark.extra_info["env_steps_per_s"] = env_steps / stats.stats.median


def test_vector_step_100k_with_edge_labels(benchmark):
    n = 100_000
    env = gym.make_vec("eor/GridWorldRollout-v0", num_envs=n, rollout_length=10**9)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(n, 2))
    _, _, _, _, info = benchmark.pedantic(env.step, args=(actions,), rounds=50, iterations=1, warmup_rounds=3)
    assert info["edge_of_reach"].shape == (n,)
    _record(benchmark, n)


def _rollout_pass(env, actions):
    env.reset(seed=1)
    for t in range(K):
        _, _, _, trunc, _ = env.step(actions[t])
    return trunc


@pytest.mark.parametrize("mode, n", [("native", 50_000), ("sync", 1_000)])
def test_full_k10_rollout_pass(benchmark, mode, n):
    kwargs = {"vectorization_mode": "sync"} if mode == "sync" else {}
    env = gym.make_vec("eor/GridWorldRollout-v0", num_envs=n, rollout_length=K, **kwargs)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(K, n, 2)).astype(np.float32)
    rounds = 20 if mode == "native" else 3
    trunc = benchmark.pedantic(_rollout_pass, args=(env, actions), rounds=rounds, iterations=1, warmup_rounds=1)
    assert np.all(trunc)
    _record(benchmark, n * K)
