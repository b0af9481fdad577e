"""Entry points of the learned-model envs `eor/{Hopper,HalfCheetah,Walker2d}Model-v0`."""

from __future__ import annotations

import os
from pathlib import Path

from ..mujoco.tasks import TaskSpec, get_task, task_from_dataset_id
from ..rollout import ArrayStarts, SingleRolloutEnv, StartStates, TruncatedRolloutVectorEnv, refuse_render_mode
from .datasets import load_transitions, transitions_checksum, transitions_content
from .dynamics import LearnedModelDynamics
from .model_file import check_dataset, load_model

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"


def shipped_model_path(dataset_id: str) -> Path:
    """Where the committed model of a dataset lives: `eor_envs/learned/models/<task>/<name>-v0.pt`."""
    from ..data.ids import parse_dataset_id
    parse_dataset_id(dataset_id)  # "unknown eor dataset id", not "no learned model at .../nope-v0.pt"
    task = task_from_dataset_id(dataset_id)
    return SHIPPED_MODELS_DIR / task.name / f"{str(dataset_id).split('/')[-1]}.pt"


def make_model_vector_env(num_envs: int = 1, task: str | TaskSpec | None = None, dataset_id: str | None = None,
                          model_path: str | os.PathLike | None = None, rollout_length: int = 5,
                          penalty: str | None = None, penalty_coef: float | None = None, dtype: str = "float32",
                          chunk_size: int = 4096, deterministic: bool = False,
                          starts: StartStates | None = None, render_mode: str | None = None
                          ) -> TruncatedRolloutVectorEnv:
    """## Description
    `num_envs` k-step rollouts in a learned dynamics ensemble, in lockstep (one batched forward of
    all members per step), starting from the observations of an offline dataset: the MOPO / MBPO /
    RAVL model environment. Same truncated-horizon semantics as the oracle envs
    (`eor/HopperOracle-v0`, ...), so learned vs true dynamics is one argument away.

    ## Action Space
    `Box(-1, 1, (act_dim,), float32)` (Hopper 3, HalfCheetah and Walker2d 6); actions outside are
    clipped; NaN/inf or a wrong shape raise ValueError.

    ## Observation Space
    `Box(-inf, inf, (obs_dim,), float64)`: the task's v5 observation (Hopper 11, others 17).

    ## Rewards
    The sampled model reward minus `penalty_coef * penalty(means, stds)` when `penalty` is named
    ("mopo": max over members of ||std||; "disagreement": ||std over members of the means||; see
    :mod:`eor_envs.learned.penalties`). `info["unpenalized_reward"]`, `info["penalty"]`,
    `info["member_means"]` [n, E, obs_dim + 1] and `info["elite"]` carry the parts; `info["diverged"]`
    flags non-finite predictions (those rows terminate, state kept, reward 0).

    ## Starting State
    Observations drawn uniformly (with replacement) from the dataset's observations, seeded by
    `reset(seed=...)`; or from the sampler `starts` when given (then no dataset is read); or
    explicit ones via `reset(options={"observations": ...})` (alias `"states"`) or the oracle's
    `options={"qpos": ..., "qvel": ...}`, optionally with `"reset_mask"`.

    ## Episode End
    Terminated when the task's `termination_from_obs` holds for the predicted next observation
    (never for HalfCheetah, except non-finite predictions); truncated after `rollout_length`
    steps. Autoreset is disabled: a done env stays done until reset.

    ## Arguments
    `num_envs`; `task` ("hopper", ... ; fixed by the registered id); `dataset_id` (default: the
    one the model was trained on); `model_path` (default: the shipped model of `dataset_id`);
    `rollout_length` k (default 5); `penalty` (None, "mopo", "disagreement" or a registered name);
    `penalty_coef` lambda (default 1.0 when a penalty is named; refused without one); `dtype`
    ("float32" or "bfloat16" matmuls);
    `chunk_size` (rows per forward pass); `deterministic` (average of the elites' means instead of
    sampling: a diagnostic mode, `info["elite"]` is then -1); `starts` (a start-state sampler of
    observations, e.g. `ArrayStarts(obs)`, instead of the dataset's). A model is refused with a
    dataset other than the one (id and checksum) it was trained on.
    """
    refuse_render_mode(render_mode)
    if model_path is None:
        if dataset_id is None:
            raise ValueError("a model env needs dataset_id (to use its shipped model) or model_path")
        model_path = shipped_model_path(dataset_id)
    saved = load_model(model_path)
    explicit_dataset = dataset_id is not None
    dataset_id = saved.dataset_id if dataset_id is None else dataset_id
    check_dataset(saved, dataset_id, None)  # a wrong id fails before any data is read
    data_task = task_from_dataset_id(dataset_id)
    spec = data_task if task is None else get_task(task)
    if spec.name != data_task.name:
        raise ValueError(f"dataset {dataset_id!r} is a {data_task.name} dataset, not {spec.name}" if explicit_dataset
                         else f"model {saved.path} is a {data_task.name} model (trained on {dataset_id!r}), not a "
                         f"{spec.name} one")
    cfg = saved.model.config
    if (cfg.obs_dim, cfg.act_dim) != (spec.obs_dim, spec.act_dim):
        raise ValueError(f"model {saved.path} has obs/act dims ({cfg.obs_dim}, {cfg.act_dim}); "
                         f"{spec.gym_id} needs ({spec.obs_dim}, {spec.act_dim})")
    if starts is None or explicit_dataset:  # the dataset is read (and checked) only when it is used
        transitions = load_transitions(dataset_id)
        checksum = transitions_checksum(transitions)
        content = transitions_content(transitions) if checksum != saved.dataset_checksum else None  # only if needed
        check_dataset(saved, dataset_id, checksum, content)
        starts = ArrayStarts(transitions["observations"]) if starts is None else starts
    dynamics = LearnedModelDynamics(saved.model, spec.termination_from_obs, penalty=penalty,
                                    penalty_coef=penalty_coef, dtype=dtype, observe_fn=spec.observe_checked,
                                    chunk_size=chunk_size, deterministic=deterministic)
    env = TruncatedRolloutVectorEnv(dynamics, starts, num_envs=num_envs,
                                    rollout_length=rollout_length)
    env.dataset_id, env.model_path, env.task = dataset_id, saved.path, spec
    return env


def make_model_env(**kwargs) -> SingleRolloutEnv:
    """The single-env form of :func:`make_model_vector_env` (a vector env of one)."""
    if kwargs.pop("num_envs", 1) != 1:
        raise ValueError("the single-env form has num_envs == 1; use gym.make_vec for more")
    render_mode = kwargs.pop("render_mode", None)
    return SingleRolloutEnv(make_model_vector_env(num_envs=1, **kwargs), render_mode)


make_model_env.__doc__ = (make_model_env.__doc__ or "") + "\n\n" + (make_model_vector_env.__doc__ or "")
