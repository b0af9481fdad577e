"""The evaluation side of the MuJoCo suite: agents trained on a dataset (with oracle or learned
rollouts) are always evaluated on the real Gymnasium v5 environment of that dataset's task."""

from __future__ import annotations

import gymnasium as gym

from .tasks import get_task, task_from_dataset_id


def eval_env_id(dataset_id: str) -> str:
    """The Gymnasium id of the evaluation env of a dataset: "eor/hopper/medium-v0" -> "Hopper-v5".

    Also accepts a task name or a v5 id ("hopper", "Hopper-v5"), which map to themselves.
    """
    try:
        return task_from_dataset_id(dataset_id).gym_id
    except ValueError:
        try:
            return get_task(dataset_id).gym_id
        except ValueError:
            raise ValueError(f"no MuJoCo evaluation env for {dataset_id!r}: expected a dataset id "
                             "'eor/<hopper|halfcheetah|walker2d>/<name>-v0' or a task name") from None


def make_eval_env(dataset_id: str, **kwargs) -> gym.Env:
    """`gym.make` of the dataset's v5 evaluation env (default v5 kwargs; `kwargs` go to `gym.make`,
    e.g. `render_mode`, `max_episode_steps`)."""
    return gym.make(eval_env_id(dataset_id), **kwargs)


def make_eval_vector_env(dataset_id: str, num_envs: int, **kwargs) -> gym.vector.VectorEnv:
    """`gym.make_vec` of the dataset's v5 evaluation env (synchronous: one process, as the machine's
    cores are the simulator's). Each env autoresets as Gymnasium's default NEXT_STEP mode does."""
    return gym.make_vec(eval_env_id(dataset_id), num_envs=num_envs, vectorization_mode="sync", **kwargs)
