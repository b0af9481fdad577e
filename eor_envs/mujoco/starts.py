"""Start states of oracle rollouts: a dataset's simulator states, or Gymnasium v5's reset distribution.

Both produce oracle states concat(qpos, qvel) [n, nq + nv] (root x included).
"""

from __future__ import annotations

import numpy as np

from ..rollout import ArrayStarts
from .tasks import TaskSpec, get_task


def dataset_start_states(dataset_id: str, task: TaskSpec | str | None = None) -> np.ndarray:
    """Full simulator states concat(qpos, qvel) [N, nq + nv] at every transition's start of a dataset.

    The dataset's steps must carry `infos["qpos"]` / `infos["qvel"]` (the eor dataset layout). These
    are the states MOPO-style rollouts start from: one per transition (each episode's final
    observation, which begins no transition, is not a start state).
    """
    qpos, qvel = _read_qpos_qvel(dataset_id)
    if task is not None:
        spec = get_task(task)
        if qpos.shape[1] != spec.nq or qvel.shape[1] != spec.nv:
            raise ValueError(f"dataset {dataset_id!r} holds states with nq={qpos.shape[1]}, nv={qvel.shape[1]}; "
                             f"{spec.gym_id} needs nq={spec.nq}, nv={spec.nv}")
    states = np.concatenate((qpos, qvel), axis=1).astype(np.float64)
    if len(states) == 0:
        raise ValueError(f"dataset {dataset_id!r} has no transitions")
    if not np.isfinite(states).all():
        raise ValueError(f"dataset {dataset_id!r} holds non-finite qpos/qvel")
    return states


def _read_qpos_qvel(dataset_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(qpos [N, nq], qvel [N, nv]) of every transition's start state: the one place a dataset is read."""
    from ..data import load_transitions  # imported here: building an env without a dataset needs no h5py

    data = load_transitions(dataset_id)
    if "qpos" not in data or "qvel" not in data:
        raise ValueError(f"dataset {dataset_id!r} carries no infos['qpos'] / infos['qvel']; "
                         "the oracle needs the full simulator state at each step")
    return np.asarray(data["qpos"]), np.asarray(data["qvel"])


class V5ResetStarts:
    """Gymnasium v5's `reset_model` distribution, batched: init_qpos + U(-s, s) and, for qvel,
    init_qvel + U(-s, s) (Hopper, Walker2d) or init_qvel + s * N(0, 1) (HalfCheetah), with s the
    task's default `reset_noise_scale`. Used when an oracle env is given no dataset."""

    NOISE = {"hopper": 5e-3, "walker2d": 5e-3, "halfcheetah": 0.1}

    def __init__(self, task: TaskSpec | str, init_qpos):
        self.task = get_task(task)
        self.init_qpos = np.asarray(init_qpos, dtype=np.float64)
        if self.init_qpos.shape != (self.task.nq,):
            raise ValueError(f"init_qpos must have shape [{self.task.nq}], got {self.init_qpos.shape}")
        self.scale = self.NOISE[self.task.name]

    def sample(self, rng: np.random.Generator, num: int) -> np.ndarray:
        s = self.scale
        qpos = self.init_qpos + rng.uniform(-s, s, size=(num, self.task.nq))
        if self.task.name == "halfcheetah":
            qvel = s * rng.standard_normal((num, self.task.nv))
        else:
            qvel = rng.uniform(-s, s, size=(num, self.task.nv))
        return np.concatenate((qpos, qvel), axis=1)


__all__ = ["ArrayStarts", "V5ResetStarts", "dataset_start_states"]
