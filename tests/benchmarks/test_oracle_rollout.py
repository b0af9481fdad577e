"""Throughput of the oracle env (k = 5 rollouts) next to raw `mujoco.rollout` on the same states and
threads, and next to a Python loop over Gymnasium's `set_state` + `step`.

Each benchmark stores `env_steps_per_s` (transitions per second) in its extra_info; compare the
medians of one run (`make bench`, or this file with `--benchmark-only --benchmark-json=...`).
With `--benchmark-disable` (`make test`) every case runs once on a batch 100 times smaller, as a
smoke test of the same code (a few seconds in all); the timed runs use the full batch sizes.
"""

from __future__ import annotations

import os
import time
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


def _raw_rollout(qpos, qvel, actions, threads):
    """The same transitions as one raw `mujoco.rollout` call: nstep = K * frame_skip, each action held
    frame_skip steps; returns a function running it (inputs prepared outside the timing)."""
    spec, model = get_task(TASK), load_model(TASK)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((len(qpos), nstate))
    init[:, 1:1 + spec.nq], init[:, 1 + spec.nq:1 + spec.nq + spec.nv] = qpos, qvel
    control = np.repeat(actions.transpose(1, 0, 2), spec.frame_skip, axis=1)  # [n, K * frame_skip, nu]
    return lambda: mj_rollout.rollout(model, datas, init, control, persistent_pool=threads > 1)[0]


def _gym_loop(qpos, qvel, actions):
    """One transition at a time through Gymnasium, as a user without the oracle would do it."""
    env = _gym_env()
    env.reset(seed=0)

    def loop():
        for i in range(len(qpos)):
            env.set_state(qpos[i], qvel[i])
            env.step(actions[0, i])
    return loop


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


@pytest.mark.parametrize("n", [10_000, 50_000])
def test_oracle_env_vs_raw_rollout_vs_gymnasium(benchmark, pool_states, n):
    """Times the oracle env (the benchmark proper) and, in each round's untimed setup, raw
    `mujoco.rollout` on the same states, actions and threads and the Gymnasium loop on the first
    GYM_STEPS of them: interleaved, so that all three see the same machine load (a shared machine)."""
    n = _size(benchmark, n)
    qpos, qvel, actions = _batch(pool_states, n)
    env = make_oracle_vector_env(n, TASK, rollout_length=K, num_threads=THREADS)
    raw = _raw_rollout(qpos, qvel, actions, THREADS)
    gym_steps = min(n, _size(benchmark, GYM_STEPS))
    loop = _gym_loop(qpos[:gym_steps], qvel[:gym_steps], actions)
    raw_s, gym_s = [], []

    def setup():
        raw_s.append(_timed(raw))
        gym_s.append(_timed(loop))

    simulated = [0]  # transitions the env really simulates: a terminated rollout is not stepped again

    def rollouts():
        env.reset(options={"qpos": qpos, "qvel": qvel})
        done, simulated[0] = np.zeros(n, dtype=bool), 0
        for t in range(K):
            simulated[0] += int((~done).sum())
            out = env.step(actions[t])
            done = out[2] | out[3]
        return out

    benchmark.group = f"hopper k={K} n={n}"
    obs, _, term, trunc, info = benchmark.pedantic(rollouts, setup=setup, rounds=3, iterations=1)
    assert np.isfinite(obs).all() and not info["diverged"].any()
    # the raw call the env is timed against makes the same transitions: its final states equal the env's for
    # every rollout that did not terminate (a terminated one stays frozen in the env, the raw call goes on), up to
    # the warm start: the raw call carries it across its 20 physics steps, the oracle starts each env step from
    # zero (docs/mujoco.md), which over 5 steps moves a few states in 10,000 by up to ~1e-7 (measured 8e-8 at 10,000
    # starts, 2026-12-20; the smoke run's 100 starts stay within 1e-9)
    spec, going = get_task(TASK), ~term
    raw_final = raw()[:, -1, 1:1 + spec.nq + spec.nv]
    assert going.any()
    np.testing.assert_allclose(env.states[going], raw_final[going], rtol=0, atol=1e-6)
    # Rates per simulated transition on both sides (the raw call simulates all n * K; crediting the env with
    # n * K too overstated it by the ~10 % of steps its terminated rollouts skip)
    seconds = benchmark.stats.stats.median if not benchmark.disabled else _timed(rollouts)
    oracle = simulated[0] / seconds
    raw_rate, gym_rate = n * K / np.median(raw_s), gym_steps / np.median(gym_s)
    benchmark.extra_info.update({
        "threads": THREADS, "transitions": n * K, "simulated_transitions": simulated[0],
        "oracle_env_steps_per_s": oracle,
        "raw_rollout_env_steps_per_s": raw_rate, "gymnasium_loop_env_steps_per_s": gym_rate,
        "wrapper_overhead": raw_rate / oracle - 1.0, "speedup_vs_gymnasium": oracle / gym_rate,
    })


