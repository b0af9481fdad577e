"""Fixtures of the evaluation tests: a valid grid-world submission and a tiny Minari Hopper dataset."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from eor_envs.evaluation import evaluate
from eor_envs.gridworld import optimal_policy
from eor_envs.leaderboard import make_submission

HOPPER_DATASET = "eor/hopper/medium-v0"
HOPPER_REF = (-20.0, 3000.0)


def grid_submission(**overrides) -> dict:
    """A valid submission built exactly as `eor submit` builds one, then `overrides` applied."""
    result = evaluate(optimal_policy, "eor/GridWorld-v0", "eor/gridworld/random-v0", episodes=4, seeds=[0, 1, 2])
    sub = make_submission([result.to_dict()], "RAVL", "gridworld", "abc1234", gradient_steps=1000,
                          rollouts_collected=50, dynamics="true", hardware="CPU 1 core", date="2026-01-02")
    sub.update(overrides)
    return sub


@pytest.fixture
def submission() -> dict:
    return grid_submission()


@pytest.fixture
def make_submission_dict():
    return grid_submission


def build_tiny_hopper_dataset(dataset_id: str = HOPPER_DATASET, ref=HOPPER_REF, steps: int = 5):
    """One short Hopper-v5 episode in the eor layout (infos qpos/qvel) with reference scores, in the
    temp MINARI_DATASETS_PATH that tests/conftest.py sets."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    env = gym.make("Hopper-v5")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    data = env.unwrapped.data
    o, q, v, a, r, te = [obs], [data.qpos.copy()], [data.qvel.copy()], [], [], []
    for _ in range(steps):
        act = rng.uniform(-1, 1, 3).astype(np.float32)
        obs, rew, term, _, _ = env.step(act)
        o.append(obs), q.append(data.qpos.copy()), v.append(data.qvel.copy()), a.append(act), r.append(rew)
        te.append(term)
    tr = [False] * (steps - 1) + [True]
    buf = EpisodeBuffer(id=0, observations=np.array(o), actions=np.array(a), rewards=np.array(r),
                        terminations=np.array(te), truncations=np.array(tr),
                        infos={"qpos": np.array(q), "qvel": np.array(v)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Minari asks for author / code permalink
        return minari.create_dataset_from_buffers(dataset_id, [buf], env="Hopper-v5", eval_env="Hopper-v5",
                                                  ref_min_score=ref[0], ref_max_score=ref[1],
                                                  algorithm_name="test", description="tiny test dataset")


@pytest.fixture
def hopper_dataset():
    build_tiny_hopper_dataset()
    return HOPPER_DATASET
