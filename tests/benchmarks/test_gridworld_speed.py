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


def test_vector_step_50k_with_labels_from_30k_dataset_starts(benchmark):
    """Edge-of-reach labels against a finite start set (ArrayStarts of 30,000 states, a grid dataset's size): the
    strip index of eor_envs.gridworld.point_reach (brute force would be 1.5e9 distance pairs a step)."""
    from eor_envs.rollout import ArrayStarts

    n, rng = 50_000, np.random.default_rng(0)
    starts = ArrayStarts(rng.uniform(-30, 30, size=(30_000, 2)))
    env = gym.make_vec("eor/GridWorldRollout-v0", num_envs=n, rollout_length=K, starts=starts)
    actions = rng.uniform(-1, 1, size=(n, 2))
    # each round: the first step of fresh rollouts (k = 10: reach radii 9 and 10, the study's setting)
    def fresh():
        env.reset(seed=0)  # (returns nothing: pedantic reads a setup's return value as the call's arguments)

    _, _, _, _, info = benchmark.pedantic(env.step, args=(actions,), setup=fresh, rounds=20, iterations=1,
                                          warmup_rounds=2)
    assert info["edge_of_reach"].shape == (n,)
    _record(benchmark, n)
