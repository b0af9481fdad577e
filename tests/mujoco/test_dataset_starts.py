"""Oracle rollouts starting from a Minari dataset's simulator states (a tiny dataset built here in the
temp MINARI_DATASETS_PATH of tests/conftest.py, in the eor MuJoCo layout)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import minari
import numpy as np
import pytest
from minari.data_collector import EpisodeBuffer
from oracle_helpers import gym_env

from eor_envs.mujoco.evaluation_env import eval_env_id, make_eval_env
from eor_envs.mujoco.oracle import make_oracle_vector_env
from eor_envs.mujoco.starts import dataset_start_states


def build_tiny_dataset(dataset_id: str, task_gym_id: str, episodes=3, steps=7, seed=0, with_state=True):
    """Episodes of a random policy with infos {"qpos", "qvel"} [T + 1, ...] (the eor layout)."""
    env = gym_env(task_gym_id)
    env.action_space.seed(seed)
    buffers = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        o, a, r, qp, qv = [obs], [], [], [env.data.qpos.copy()], [env.data.qvel.copy()]
        for _ in range(steps):
            act = env.action_space.sample()
            obs, rew, _, _, _ = env.step(act)
            o.append(obs), a.append(act), r.append(rew)
            qp.append(env.data.qpos.copy()), qv.append(env.data.qvel.copy())
        infos = {"qpos": np.array(qp), "qvel": np.array(qv)} if with_state else {"other": np.zeros(steps + 1)}
        buffers.append(EpisodeBuffer(observations=np.array(o), actions=np.array(a), rewards=r,
                                     terminations=[False] * steps, truncations=[False] * (steps - 1) + [True],
                                     infos=infos))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers(dataset_id, buffers, env=task_gym_id, algorithm_name="random")
    qpos = np.concatenate([b.infos["qpos"][:-1] for b in buffers]) if with_state else None
    qvel = np.concatenate([b.infos["qvel"][:-1] for b in buffers]) if with_state else None
    return qpos, qvel


def test_rollouts_start_from_dataset_states():
    qpos, qvel = build_tiny_dataset("eor/hopper/random-v0", "Hopper-v5")
    states = dataset_start_states("eor/hopper/random-v0", "hopper")
    np.testing.assert_array_equal(states, np.concatenate((qpos, qvel), axis=1))  # T per episode, not T + 1
    env = gym.make_vec("eor/HopperOracle-v0", num_envs=50, dataset_id="eor/hopper/random-v0", num_threads=1)
    obs, info = env.reset(seed=0)
    start = np.concatenate((info["qpos"], info["qvel"]), axis=1)
    rows = (start[:, None, :] == states[None]).all(axis=2)
    assert rows.any(axis=1).all()  # every start is a dataset state ...
    assert rows.any(axis=0).sum() > 5  # ... drawn with replacement across many of them
    np.testing.assert_array_equal(obs, env.dynamics.task.observe(info["qpos"], info["qvel"]))
    obs2, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, obs2)


def test_dataset_of_another_task_or_without_states_is_refused():
    build_tiny_dataset("eor/walker2d/random-v0", "Walker2d-v5")
    with pytest.raises(ValueError, match="nq=9"):
        dataset_start_states("eor/walker2d/random-v0", "hopper")
    with pytest.raises(ValueError, match="not a Hopper-v5 dataset"):
        make_oracle_vector_env(2, "hopper", dataset_id="eor/walker2d/random-v0")
    build_tiny_dataset("eor/halfcheetah/random-v0", "HalfCheetah-v5", with_state=False)
    with pytest.raises(ValueError, match="qpos"):
        make_oracle_vector_env(2, "halfcheetah", dataset_id="eor/halfcheetah/random-v0")


def test_evaluation_env_is_the_real_v5_env():
    assert eval_env_id("eor/hopper/medium-v0") == "Hopper-v5"
    assert eval_env_id("eor/halfcheetah/mixed-v0") == "HalfCheetah-v5"
    assert eval_env_id("eor/walker2d/medexp-v0") == "Walker2d-v5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = make_eval_env("eor/walker2d/random-v0")
    assert env.spec.id == "Walker2d-v5" and env.spec.max_episode_steps == 1000
    with pytest.raises(ValueError, match="no MuJoCo evaluation env"):
        eval_env_id("eor/gridworld/random-v0")
