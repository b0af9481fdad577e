"""Reference scores and the choice of behaviour policies, as D4RL defines them.

* `ref_min_score` — mean undiscounted return of the uniform-random policy over 100 episodes.
* `ref_max_score` — mean return of the expert (the final SAC checkpoint, deterministic) over 100 episodes.
* "medium" — the SAC checkpoint (not the final one, not one still acting at random) whose deterministic
  mean return is closest to one third of the expert's.

:func:`select_policies` measures all of this once from the shipped checkpoints and writes
`datasets/policies/<task>/selection.json`; builds read that file, so every dataset of a task carries
the same reference scores. The grid world's reference scores are the exact-dynamics constants of
:mod:`eor_envs.gridworld.values` (1e6 episodes each, far tighter than 100).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from ..atomic import atomic_write_json, read_json
from ..gridworld import OPTIMAL_RETURN, RANDOM_RETURN
from ..gridworld.values import REFERENCE_EPISODES as GRID_REFERENCE_EPISODES
from .collect import collect_episodes
from .ids import MUJOCO_TASKS, parse_dataset_id, recipes_dir
from .policies import ActorPolicy, UniformRandomPolicy

REFERENCE_EPISODES = 100
CHECKPOINT_EPISODES = 20
SELECTION_SEED = 20_240_501  # evaluation episodes are seeded, so a re-run gives the same file


def policies_dir(task: str) -> Path:
    return recipes_dir() / "policies" / task


def mean_return(gym_id: str, policy, episodes: int, seed: int) -> tuple[float, float]:
    """(mean, standard error) of the undiscounted return of `policy` over `episodes` seeded episodes."""
    eps = collect_episodes(lambda: gym.make(gym_id), policy, None, seed, num_envs=20, num_episodes=episodes)
    r = np.array([sum(e.rewards) for e in eps])
    return float(r.mean()), float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0


def select_policies(task: str, checkpoint_episodes: int = CHECKPOINT_EPISODES,
                    reference_episodes: int = REFERENCE_EPISODES, progress=print) -> dict:
    """Evaluate every shipped checkpoint of `task`, pick expert and medium, write selection.json."""
    if task not in MUJOCO_TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(MUJOCO_TASKS)}")
    gym_id, pdir = MUJOCO_TASKS[task], policies_dir(task)
    index = read_json(pdir / "index.json")
    ckpts = sorted(index["checkpoints"], key=lambda c: c["step"])
    if len(ckpts) < 2:
        raise ValueError(f"{pdir} has {len(ckpts)} checkpoints; need at least 2 to choose medium and expert")
    rows = []
    for c in ckpts:
        m, se = mean_return(gym_id, ActorPolicy(pdir / c["file"], stochastic=False), checkpoint_episodes,
                            SELECTION_SEED)
        rows.append({"step": c["step"], "file": c["file"], "return": m, "stderr": se,
                     "random_actions": c["random_actions"]})
        progress(f"{task} checkpoint {c['step']:7d}: {m:9.1f} +- {se:.1f} ({checkpoint_episodes} episodes)")
    expert = rows[-1]
    ref_max, ref_max_se = mean_return(gym_id, ActorPolicy(pdir / expert["file"], stochastic=False),
                                      reference_episodes, SELECTION_SEED + 1)
    ref_min, ref_min_se = mean_return(gym_id, UniformRandomPolicy(gym.make(gym_id).action_space),
                                      reference_episodes, SELECTION_SEED + 2)
    candidates = [r for r in rows[:-1] if not r["random_actions"]] or rows[:-1]
    medium = min(candidates, key=lambda r: abs(r["return"] - ref_max / 3.0))
    doc = {
        "task": task, "gym_id": gym_id,
        "expert": {"step": expert["step"], "file": expert["file"]},
        "medium": {"step": medium["step"], "file": medium["file"], "return": medium["return"],
                   "fraction_of_expert": medium["return"] / ref_max},
        "ref_max_score": ref_max, "ref_max_stderr": ref_max_se,
        "ref_min_score": ref_min, "ref_min_stderr": ref_min_se,
        "reference_episodes": reference_episodes, "checkpoint_episodes": checkpoint_episodes,
        "seed": SELECTION_SEED, "checkpoint_every": index["config"]["checkpoint_every"],
        "warmup_steps": index["config"]["warmup_steps"], "checkpoints": rows,
    }
    atomic_write_json(pdir / "selection.json", doc, indent=1)
    progress(f"{task}: expert step {expert['step']} ref_max {ref_max:.1f}, ref_min {ref_min:.1f}, "
             f"medium step {medium['step']} ({medium['return']:.1f} = {medium['return'] / ref_max:.2f} x expert)")
    return doc


def load_selection(task: str) -> dict:
    path = policies_dir(task) / "selection.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: train the behaviour policies (python -m agents.online) "
                                f"and run `eor datasets select-policies {task}`")
    return read_json(path)


def reference_scores(dataset_id: str) -> tuple[float, float]:
    """(ref_min_score, ref_max_score) stored with `dataset_id`."""
    env_name, _ = parse_dataset_id(dataset_id)
    if env_name == "gridworld":
        return RANDOM_RETURN, OPTIMAL_RETURN
    sel = load_selection(env_name)
    return float(sel["ref_min_score"]), float(sel["ref_max_score"])


def reference_episodes(dataset_id: str) -> int:
    """How many episodes each of `dataset_id`'s reference scores averages (Minari's
    `num_episodes_average_score`): 1e6 for the grid world's constants, else the selection's count."""
    env_name, _ = parse_dataset_id(dataset_id)
    if env_name == "gridworld":
        return GRID_REFERENCE_EPISODES
    return int(load_selection(env_name)["reference_episodes"])
