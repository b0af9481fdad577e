"""Throughput of the oracle env (k = 5 rollouts) next to raw `mujoco.rollout` on the same states and
threads, and next to a Python loop over Gymnasium's `set_state` + `step`.

Each benchmark stores `env_steps_per_s` (transitions per second) in its extra_info; compare the
medians of one run (`make bench`, or this file with `--benchmark-only --benchmark-json=...`).
With `--benchmark-disable` (`make test`) every case runs once on a batch 100 times smaller, as a
smoke test of the same code (a few seconds in all); the timed runs use the full batch sizes.
"""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from mujoco import rollout as mj_rollout

from eor_envs.mujoco.oracle import default_num_threads, load_model, make_oracle_vector_env
from eor_envs.mujoco.tasks import get_task

TASK = "hopper"
K = 5
THREADS = int(os.environ.get("EOR_BENCH_THREADS", default_num_threads()))
GYM_STEPS = 2_000  # the Python loop is slow: time a fixed number of transitions


def _gym_env():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(get_task(TASK).gym_id).unwrapped


@pytest.fixture(scope="module")
def pool_states():
    """500 states visited by a random policy in Hopper-v5 (dataset-like), drawn from below."""
    env = _gym_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    qpos, qvel = [], []
    while len(qpos) < 500:
        _, _, term, _, _ = env.step(env.action_space.sample())
        qpos.append(env.data.qpos.copy())
        qvel.append(env.data.qvel.copy())
        if term:
            env.reset()
    return np.array(qpos), np.array(qvel)


def _size(benchmark, n: int) -> int:
    """The batch size to run: n when timing, n // 100 in the untimed smoke run."""
    return n // 100 if benchmark.disabled else n


def _batch(pool_states, n, seed=0):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(pool_states[0]), size=n)
    actions = rng.uniform(-1, 1, size=(K, n, get_task(TASK).act_dim))
    return pool_states[0][idx], pool_states[1][idx], actions


@pytest.mark.parametrize("n", [10_000, 50_000])
def test_oracle_env(benchmark, pool_states, n):
    n = _size(benchmark, n)
    qpos, qvel, actions = _batch(pool_states, n)
    env = make_oracle_vector_env(n, TASK, rollout_length=K, num_threads=THREADS)

    def rollouts():
        env.reset(options={"qpos": qpos, "qvel": qvel})
        for t in range(K):
            out = env.step(actions[t])
        return out

    benchmark.group = f"hopper k={K} n={n}"
    obs, _, _, trunc, info = benchmark.pedantic(rollouts, rounds=3, iterations=1, warmup_rounds=0)
    assert trunc.sum() + info["diverged"].sum() <= n and np.isfinite(obs).all()
    _record(benchmark, n * K)


@pytest.mark.parametrize("n", [10_000, 50_000])
def test_raw_mujoco_rollout(benchmark, pool_states, n):
    """The same transitions as one raw call: nstep = K * frame_skip, each action held frame_skip steps."""
    n = _size(benchmark, n)
    qpos, qvel, actions = _batch(pool_states, n)
    spec, model = get_task(TASK), load_model(TASK)
    datas = [mujoco.MjData(model) for _ in range(THREADS)]
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((n, nstate))
    init[:, 1:1 + spec.nq], init[:, 1 + spec.nq:1 + spec.nq + spec.nv] = qpos, qvel
    control = np.repeat(actions.transpose(1, 0, 2), spec.frame_skip, axis=1)  # [n, K * frame_skip, nu]

    def raw():
        return mj_rollout.rollout(model, datas, init, control, persistent_pool=THREADS > 1)

    benchmark.group = f"hopper k={K} n={n}"
    state, _ = benchmark.pedantic(raw, rounds=3, iterations=1, warmup_rounds=0)
    assert state.shape == (n, K * spec.frame_skip, nstate)
    _record(benchmark, n * K)


def test_gymnasium_python_loop(benchmark, pool_states):
    """One transition at a time through Gymnasium, as a user without the oracle would do it."""
    steps = _size(benchmark, GYM_STEPS)
    qpos, qvel, actions = _batch(pool_states, steps)
    env = _gym_env()
    env.reset(seed=0)

    def loop():
        for i in range(steps):
            env.set_state(qpos[i], qvel[i])
            env.step(actions[0, i])

    benchmark.group = "gymnasium set_state + step"
    benchmark.pedantic(loop, rounds=3, iterations=1, warmup_rounds=0)
    _record(benchmark, steps)


def _record(benchmark, transitions: int) -> None:
    benchmark.extra_info["transitions"] = transitions
    benchmark.extra_info["threads"] = THREADS
    stats = getattr(benchmark, "stats", None)
    if stats is not None:  # None under --benchmark-disable
        benchmark.extra_info["env_steps_per_s"] = transitions / stats.stats.median
