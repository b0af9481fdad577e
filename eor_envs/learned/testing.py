"""Constructor arguments that make the model envs buildable without a dataset or a trained model.

For registry-wide tests (check_env, seeding, pickling, single vs vector env) that must build every
registered id: an untrained ensemble (fixed seed) saved to `directory`, healthy start observations
(so Hopper/Walker2d rollouts do not terminate at once), and the deterministic mode, whose steps do
not depend on the env's random stream (so a vector env and single envs stepped from the same states
agree). Nothing here is a model of any data.
"""

from __future__ import annotations

import os

import numpy as np

from ..mujoco.tasks import get_task
from ..rollout import ArrayStarts

MODEL_IDS = {"eor/HopperModel-v0": "hopper", "eor/HalfCheetahModel-v0": "halfcheetah",
             "eor/Walker2dModel-v0": "walker2d"}


def registry_make_kwargs(directory: str | os.PathLike, seed: int = 0) -> dict[str, dict]:
    """{env id: kwargs for gym.make / gym.make_vec} for the three learned-model ids."""
    from .ensemble import EnsembleConfig, GaussianEnsemble
    from .model_file import save_model

    out = {}
    for env_id, name in MODEL_IDS.items():
        task = get_task(name)
        path = os.path.join(os.fspath(directory), f"untrained-{name}.pt")
        model = GaussianEnsemble(EnsembleConfig(obs_dim=task.obs_dim, act_dim=task.act_dim), seed=seed)
        save_model(path, model, f"eor/{name}/random-v0", "untrained (no dataset)")
        starts = np.zeros((16, task.obs_dim))
        starts[:, 0] = 1.25 + 0.01 * np.arange(16)  # torso height: healthy for Hopper and Walker2d
        out[env_id] = {"model_path": path, "starts": ArrayStarts(starts), "deterministic": True}
    return out
