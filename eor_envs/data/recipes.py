"""Build recipes: everything that determines a dataset, so that `eor datasets build` recreates it exactly.

A :class:`Recipe` is a list of :class:`Source` s (a behaviour policy and its share of the transitions),
a seed and a size. The sources of each kind:

* random  — uniform random actions (all tasks; the grid world's are episodes of H = 30 from mu0).
* medium  — the medium SAC checkpoint, sampling from its stochastic policy (as D4RL's medium sets).
* mixed   — (D4RL "medium-replay") what the training run saw up to the medium checkpoint, replayed from
  the shipped checkpoints: the warm-up's uniform random actions, then for each checkpoint interval
  [s, s + C) the policy of the checkpoint at s, stochastic as during training, each with the share of
  the run's env steps that it covered (the replay buffer itself is not shipped).
* medexp  — half medium-policy, half expert-policy episodes (both stochastic).
* noisy-optimal (grid world) — the closed-form optimal action plus N(0, 1) noise per axis, clipped.

Sizes: 100k transitions per MuJoCo set (medexp: 50k medium + 50k expert), 30k (1000 episodes) per
grid-world set; whole episodes only, so each source contributes the shortest run of episodes reaching
its share. (D4RL's sets are 1M, medium-replay 0.2-0.4M and medexp 2M; ours are sized so that a build
takes minutes on the project's 2 shared cores.)
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

from .ids import GRIDWORLD_ENV_ID, MUJOCO_TASKS, parse_dataset_id, recipes_dir
from .reference import load_selection

MUJOCO_SIZE = 100_000
GRIDWORLD_SIZE = 30_000
NUM_ENVS = 16  # envs stepped side by side: part of the recipe (batched float32 forwards may round by batch)


@dataclass(frozen=True)
class Source:
    """`policy`: "random", "gridworld-noisy-optimal" or a policy file relative to `datasets/`."""

    policy: str
    share: float
    stochastic: bool = True
    label: str = ""


@dataclass(frozen=True)
class Recipe:
    dataset_id: str
    env_id: str
    num_transitions: int
    seed: int
    sources: tuple[Source, ...]
    algorithm_name: str
    description: str
    num_envs: int = NUM_ENVS

    def __post_init__(self):
        total = sum(s.share for s in self.sources)
        if not self.sources or abs(total - 1.0) > 1e-9 or any(s.share <= 0 for s in self.sources):
            raise ValueError(f"{self.dataset_id}: source shares must be positive and sum to 1, got {total}")

    def source_sizes(self) -> list[int]:
        """Transitions per source; rounding goes to the last source so the sizes add up exactly."""
        sizes = [round(s.share * self.num_transitions) for s in self.sources[:-1]]
        return sizes + [self.num_transitions - sum(sizes)]

    def as_dict(self) -> dict:
        return {"dataset_id": self.dataset_id, "env_id": self.env_id, "num_transitions": self.num_transitions,
                "seed": self.seed, "num_envs": self.num_envs, "algorithm_name": self.algorithm_name,
                "sources": [{"policy": s.policy, "share": s.share, "stochastic": s.stochastic, "label": s.label}
                            for s in self.sources]}


def recipe_seed(dataset_id: str) -> int:
    """A fixed seed per id (CRC32 of the id), stable when ids are added or reordered."""
    return zlib.crc32(dataset_id.encode())


def _policy_file(task: str, file: str) -> str:
    return f"policies/{task}/{file}"


def _mixed_sources(task: str, sel: dict) -> tuple[Source, ...]:
    medium_step, every, warmup = sel["medium"]["step"], sel["checkpoint_every"], sel["warmup_steps"]
    files = {c["step"]: c["file"] for c in sel["checkpoints"]}
    sources = []
    if warmup > 0:
        sources.append(Source("random", min(warmup, medium_step) / medium_step, True, f"warm-up steps 0-{warmup}"))
    for start in range(warmup, medium_step, every):
        if start == 0:
            continue  # no checkpoint before training; covered by the warm-up
        sources.append(Source(_policy_file(task, files[start]), every / medium_step, True,
                              f"checkpoint {start} (steps {start}-{start + every})"))
    return tuple(sources)


def get_recipe(dataset_id: str) -> Recipe:
    env_name, kind = parse_dataset_id(dataset_id)
    seed = recipe_seed(dataset_id)
    if env_name == "gridworld":
        if kind == "random":
            src, alg = Source("random", 1.0, True, "uniform random actions"), "uniform-random"
            desc = "Uniform-random-policy episodes of H = 30 steps from mu0 = U([-2, 2]^2) in eor/GridWorld-v0."
        else:
            src, alg = Source("gridworld-noisy-optimal", 1.0, True, "optimal + N(0, 1)"), "noisy-optimal"
            desc = ("Episodes of H = 30 from mu0 in eor/GridWorld-v0 under the optimal action clip(g - s, -1, 1) "
                    "plus N(0, 1) noise per axis, clipped to [-1, 1].")
        return Recipe(dataset_id, GRIDWORLD_ENV_ID, GRIDWORLD_SIZE, seed, (src,), alg, desc)

    gym_id = MUJOCO_TASKS[env_name]
    state = "Infos hold the full MuJoCo state (qpos with root x, qvel) at every observation."
    if kind == "random":
        return Recipe(dataset_id, gym_id, MUJOCO_SIZE, seed, (Source("random", 1.0, True, "uniform random"),),
                      "uniform-random", f"Uniform random actions in {gym_id}. {state}")
    sel = load_selection(env_name)
    medium = Source(_policy_file(env_name, sel["medium"]["file"]), 1.0, True, f"medium (step {sel['medium']['step']})")
    expert = Source(_policy_file(env_name, sel["expert"]["file"]), 0.5, True, f"expert (step {sel['expert']['step']})")
    sac = "SAC (agents.online)"
    if kind == "medium":
        return Recipe(dataset_id, gym_id, MUJOCO_SIZE, seed, (medium,), sac,
                      f"Stochastic medium SAC policy (about 1/3 of the expert's return) in {gym_id}. {state}")
    if kind == "medexp":
        half = Source(medium.policy, 0.5, True, medium.label)
        return Recipe(dataset_id, gym_id, MUJOCO_SIZE, seed, (half, expert), sac,
                      f"Half medium-policy, half expert-policy episodes (stochastic SAC) in {gym_id}. {state}")
    return Recipe(dataset_id, gym_id, MUJOCO_SIZE, seed, _mixed_sources(env_name, sel), sac,
                  f"Replay of the SAC training run up to the medium checkpoint (D4RL medium-replay): warm-up random "
                  f"actions, then each checkpoint's stochastic policy for its share of the steps, in {gym_id}. "
                  f"{state}")


def policy_path(source: Source) -> Path:
    """Absolute path of a source's policy file (sources store it relative to `datasets/`)."""
    return recipes_dir() / source.policy
