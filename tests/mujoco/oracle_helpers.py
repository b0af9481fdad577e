"""Helpers of the MuJoCo oracle tests: Gymnasium's own v5 envs and dataset-like states from them."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

from eor_envs.mujoco.tasks import get_task

TASKS = ["hopper", "halfcheetah", "walker2d"]


def gym_env(task: str):
    """The unwrapped v5 env of a task (no TimeLimit/checker wrappers between us and the simulator)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(get_task(task).gym_id).unwrapped


def dataset_like_states(task: str, num: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(qpos [num, nq], qvel [num, nv]) visited by a random policy in the v5 env (resetting on
    termination), plus a fifth of them with velocities scaled up so that |qvel| > 10 (clipped in the
    Hopper/Walker2d observation) occurs. Like a dataset's states: reachable, some about to fall."""
    env = gym_env(task)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    qpos, qvel = [], []
    while len(qpos) < num:
        _, _, term, _, _ = env.step(env.action_space.sample())
        qpos.append(env.data.qpos.copy())
        qvel.append(env.data.qvel.copy())
        if term or len(qpos) % 50 == 0:
            env.reset()
    qpos, qvel = np.array(qpos), np.array(qvel)
    qvel[::5] *= 4.0
    return qpos, qvel
