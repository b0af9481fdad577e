"""Every `gymnasium.register` call of eor: the one list of environment ids.

Importing :mod:`eor_envs` runs this module (Gymnasium 1.x has no plugin entry points).
Entry points are strings so that registering imports nothing heavy (no mujoco, no torch).
One function per family of environments; `register_all` calls them in order.
"""

from __future__ import annotations

import gymnasium as gym


def _register_gridworld() -> None:
    gym.register(
        id="eor/GridWorld-v0",
        entry_point="eor_envs.gridworld.env:GridWorldEnv",
        vector_entry_point="eor_envs.gridworld.env:GridWorldVectorEnv",
    )
    gym.register(
        id="eor/GridWorldRollout-v0",
        entry_point="eor_envs.gridworld.env:make_rollout_env",
        vector_entry_point="eor_envs.gridworld.env:make_rollout_vector_env",
        kwargs={"rollout_length": 10},
    )
    # Variant (agents study): k = 5, so the goal's y = 8 lies outside the 5-step reach box [-7, 7]^2.
    gym.register(
        id="eor/GridWorldRolloutK5-v0",
        entry_point="eor_envs.gridworld.env:make_rollout_env",
        vector_entry_point="eor_envs.gridworld.env:make_rollout_vector_env",
        kwargs={"rollout_length": 5},
    )


# (id prefix, task name) of the MuJoCo tasks; the oracle and the learned-model families share it.
MUJOCO_TASKS = (("Hopper", "hopper"), ("HalfCheetah", "halfcheetah"), ("Walker2d", "walker2d"))


def _task_entry_points(family: str, task: str) -> dict:
    """The id fixes the task: eor_envs.entry_points refuses a `task` keyword that names another one."""
    return {"entry_point": f"eor_envs.entry_points:make_{task}_{family}_env",
            "vector_entry_point": f"eor_envs.entry_points:make_{task}_{family}_vector_env"}


def _register_mujoco_oracle() -> None:
    """eor/{Hopper,HalfCheetah,Walker2d}Oracle-v0: k-step rollouts in the true simulator."""
    for prefix, task in MUJOCO_TASKS:
        gym.register(
            id=f"eor/{prefix}Oracle-v0",
            **_task_entry_points("oracle", task),
            kwargs={"task": task, "rollout_length": 5},
        )


def _register_learned_models() -> None:
    """eor/{Hopper,HalfCheetah,Walker2d}Model-v0: k-step rollouts in a learned ensemble."""
    for prefix, task in MUJOCO_TASKS:
        gym.register(
            id=f"eor/{prefix}Model-v0",
            **_task_entry_points("model", task),
            kwargs={"task": task, "rollout_length": 5, "penalty": None, "penalty_coef": None},
        )


def register_all() -> None:
    if "eor/GridWorld-v0" in gym.registry:  # idempotent: a second call must not re-register
        return
    _register_gridworld()
    _register_mujoco_oracle()
    _register_learned_models()


def registered_ids() -> list[str]:
    """All eor ids currently registered (the registry that tests are parametrised over)."""
    return sorted(i for i in gym.registry if i.startswith("eor/"))
