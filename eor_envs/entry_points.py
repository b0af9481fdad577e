"""The per-task entry points of the MuJoCo families (`eor/HopperOracle-v0`, `eor/Walker2dModel-v0`, ...).

The id names the task, so the task is not an argument a user can override: Gymnasium merges `gym.make`'s keyword
arguments into the registered ones, and with one shared entry point `gym.make("eor/HopperOracle-v0",
task="walker2d")` would give a Walker2d env under the Hopper id (its spec, recorded by wrappers and by Minari,
would say Hopper). Each entry point here is the family's factory with the task fixed: `task` may be passed only as
the id's own task (as the registry passes it, so `spec.kwargs["task"]` still says which task an id is).

`make_<task>_<family>_env` and `make_<task>_<family>_vector_env`, for task in hopper, halfcheetah, walker2d and
family in oracle, model; the family modules are imported on the first call (registering imports nothing heavy).
"""

from __future__ import annotations

import importlib

from .registration import MUJOCO_TASKS

FAMILIES = {  # family -> (module, single-env factory, vector-env factory, id suffix)
    "oracle": ("eor_envs.mujoco.oracle", "make_oracle_env", "make_oracle_vector_env", "Oracle-v0"),
    "model": ("eor_envs.learned.env", "make_model_env", "make_model_vector_env", "Model-v0"),
}


def _with_task(family: str, vector: bool, prefix: str, task: str):
    module, single_name, vector_name, suffix = FAMILIES[family]
    env_id = f"eor/{prefix}{suffix}"

    def make(**kwargs):
        from .mujoco.tasks import get_task

        given = kwargs["task"] = task if kwargs.get("task") is None else kwargs["task"]
        if get_task(given) is not get_task(task):
            raise ValueError(f"{env_id} is the {task} task; task={given!r} cannot change it: that task is "
                             f"'eor/{_prefix_of(get_task(given).name)}{suffix}'")
        return getattr(importlib.import_module(module), vector_name if vector else single_name)(**kwargs)

    make.__name__ = make.__qualname__ = f"make_{task}_{family}_{'vector_' if vector else ''}env"
    factory = f"{module}.{vector_name if vector else single_name}"
    make.__doc__ = f"Entry point of {env_id}{' (vector form)' if vector else ''}: {factory} with task={task!r}."
    return make


def _prefix_of(task: str) -> str:
    return next(prefix for prefix, name in MUJOCO_TASKS if name == task)


for _prefix, _task in MUJOCO_TASKS:
    for _family in FAMILIES:
        for _vector in (False, True):
            _make = _with_task(_family, _vector, _prefix, _task)
            globals()[_make.__name__] = _make
