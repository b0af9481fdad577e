"""Every `gymnasium.register` call of eor: the one list of environment ids.

Importing :mod:`eor_envs` runs this module (Gymnasium 1.x has no plugin entry points).
Entry points are strings so that registering imports nothing heavy.
"""

from __future__ import annotations

import gymnasium as gym

GRIDWORLD_IDS = ("eor/GridWorld-v0", "eor/GridWorldRollout-v0")


def register_all() -> None:
    if "eor/GridWorld-v0" in gym.registry:  # idempotent: a second import must not warn
        return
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


def registered_ids() -> list[str]:
    """All eor ids currently registered (the registry that tests are parametrised over)."""
    return sorted(i for i in gym.registry if i.startswith("eor/"))
