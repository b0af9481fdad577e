"""Cross-check with the oracle: from a dataset's stored state, the dataset's action reproduces its next
observation and reward in the oracle env (eor/HopperOracle-v0 dynamics) and in Gymnasium's own env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from eor_envs.data import load_transitions
from eor_envs.data.build import build_dataset


@pytest.mark.parametrize("task,gym_id", [("hopper", "Hopper-v5"), ("walker2d", "Walker2d-v5"),
                                         ("halfcheetah", "HalfCheetah-v5")])
def test_oracle_reproduces_dataset_transitions(task, gym_id, make_recipe):
    from eor_envs.mujoco.oracle import make_oracle_vector_env

    dataset_id = f"eor/{task}/random-v0"
    build_dataset(dataset_id, recipe=make_recipe(dataset_id, gym_id, 120), reference=(0.0, 1.0))
    t = load_transitions(dataset_id)
    n = len(t["rewards"])
    env = make_oracle_vector_env(num_envs=n, task=task, rollout_length=1, num_threads=1)
    obs, _ = env.reset(seed=0, options={"qpos": t["qpos"], "qvel": t["qvel"]})
    np.testing.assert_array_equal(obs, t["observations"])
    nxt, rew, term, _, info = env.step(t["actions"])
    # The data was collected in a Gymnasium env whose solver warm start carries over between steps; the
    # oracle starts each step from a zero warm start, so agreement is to solver tolerance, not bit-exact.
    np.testing.assert_allclose(nxt, t["next_observations"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(info["qpos"], t["next_qpos"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(rew, t["rewards"], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(term, t["terminals"])
    env.close()


def test_gymnasium_set_state_reproduces_dataset_transitions(make_recipe):
    dataset_id = "eor/hopper/random-v0"
    build_dataset(dataset_id, recipe=make_recipe(dataset_id, "Hopper-v5", 60), reference=(0.0, 1.0))
    t = load_transitions(dataset_id)
    env = gym.make("Hopper-v5")
    env.reset(seed=0)
    for i in range(len(t["rewards"])):
        env.unwrapped.set_state(t["qpos"][i], t["qvel"][i])
        o, r, term, _, _ = env.step(t["actions"][i])
        np.testing.assert_allclose(o, t["next_observations"][i], rtol=0, atol=1e-7)
        assert r == pytest.approx(t["rewards"][i], abs=1e-6) and term == t["terminals"][i]
