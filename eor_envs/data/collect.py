"""Deterministic episode collection: many single envs stepped in lockstep, one batched policy call per step.

Seeding does not depend on how many envs run side by side: episode `i` of a collection with seed `s`
always resets its env with a seed drawn from `default_rng([s, i])` and draws its action noise from that
same generator. The policy's batched forward pass does (its matmuls round differently at other batch
sizes, ~1e-6), so a collection is reproduced bit for bit at the same `num_envs` (the recipes fix it). The collection is
the shortest prefix of episodes 0, 1, 2, ... whose transitions add up to at least the target (whole
episodes only, as D4RL's trajectories end in a termination or timeout).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import gymnasium as gym
import numpy as np


class BatchedPolicy(Protocol):
    """`sample(obs [n, obs_dim], rngs: one Generator per row) -> actions [n, act_dim]`.

    A stochastic policy draws its noise for row j from `rngs[j]` only (that is what makes episodes
    independent of their batch-mates); a deterministic one ignores `rngs`.
    """

    def sample(self, obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray: ...


@dataclass
class Episode:
    """One episode in Minari's layout: observations/infos have T+1 rows, everything else T."""

    seed: int
    observations: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    terminations: list = field(default_factory=list)
    truncations: list = field(default_factory=list)
    infos: dict[str, list] = field(default_factory=dict)

    def add_state(self, state: dict[str, np.ndarray]) -> None:
        for key, val in state.items():
            self.infos.setdefault(key, []).append(val)

    def arrays(self, obs_dtype, act_dtype) -> dict:
        """The episode as NumPy arrays (what `minari.data_collector.EpisodeBuffer` is built from)."""
        return {
            "observations": np.asarray(self.observations, dtype=obs_dtype),
            "actions": np.asarray(self.actions, dtype=act_dtype),
            "rewards": np.asarray(self.rewards, dtype=np.float64),
            "terminations": np.asarray(self.terminations, dtype=bool),
            "truncations": np.asarray(self.truncations, dtype=bool),
            # {} when an env stores no infos (the grid world): Minari's EpisodeData.infos is a dict, never None
            "infos": {k: np.asarray(v, dtype=np.float64) for k, v in self.infos.items()},
        }

    def __len__(self) -> int:
        return len(self.rewards)


def mujoco_state(env: gym.Env) -> dict[str, np.ndarray]:
    """The full simulator state of a Gymnasium MuJoCo env (qpos includes the root x)."""
    data = env.unwrapped.data
    return {"qpos": data.qpos.copy(), "qvel": data.qvel.copy()}


def episode_rng(seed: int, index: int) -> tuple[np.random.Generator, int]:
    """(action-noise generator, env reset seed) of episode `index` of a collection seeded `seed`."""
    rng = np.random.default_rng([int(seed), int(index)])
    return rng, int(rng.integers(0, 2**31 - 1))


def collect_episodes(make_env: Callable[[], gym.Env], policy: BatchedPolicy, num_transitions: int | None,
                     seed: int, num_envs: int = 16, state_fn: Callable[[gym.Env], dict] | None = None,
                     num_episodes: int | None = None) -> list[Episode]:
    """Shortest prefix of episodes 0, 1, ... (seeded by `seed`) with >= `num_transitions` transitions,
    or exactly episodes 0 .. `num_episodes` - 1 when that is given instead.

    `make_env` builds one env (with its TimeLimit); `state_fn(env)`, if given, is recorded in the
    episode's infos at every observation (e.g. :func:`mujoco_state`).
    """
    if (num_transitions is None) == (num_episodes is None):
        raise ValueError("give exactly one of num_transitions and num_episodes")
    if (num_transitions is not None and num_transitions < 1) or (num_episodes is not None and num_episodes < 1):
        raise ValueError(f"need a positive target, got num_transitions={num_transitions}, "
                         f"num_episodes={num_episodes}")
    if num_episodes is not None:
        num_envs = min(num_envs, num_episodes)
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    envs = [make_env() for _ in range(num_envs)]
    done: dict[int, Episode] = {}
    slots: list[tuple[int, Episode, np.random.Generator] | None] = [None] * num_envs
    next_index, prefix_end, prefix_steps = 0, 0, 0
    obs = [None] * num_envs

    def start(j: int) -> None:
        nonlocal next_index
        rng, env_seed = episode_rng(seed, next_index)
        ep = Episode(seed=env_seed)
        o, _ = envs[j].reset(seed=env_seed)
        ep.observations.append(o)
        if state_fn is not None:
            ep.add_state(state_fn(envs[j]))
        slots[j], obs[j] = (next_index, ep, rng), o
        next_index += 1

    def complete() -> bool:
        return prefix_end >= num_episodes if num_episodes is not None else prefix_steps >= num_transitions

    try:
        for j in range(num_envs):
            start(j)
        while not complete():
            live = [j for j in range(num_envs) if slots[j] is not None]
            acts = policy.sample(np.stack([obs[j] for j in live]), [slots[j][2] for j in live])
            for row, j in enumerate(live):
                index, ep, _ = slots[j]
                o, r, term, trunc, _ = envs[j].step(acts[row])
                ep.actions.append(acts[row])
                ep.observations.append(o)
                ep.rewards.append(float(r))
                ep.terminations.append(bool(term))
                ep.truncations.append(bool(trunc))
                if state_fn is not None:
                    ep.add_state(state_fn(envs[j]))
                obs[j] = o
                if term or trunc:
                    done[index] = ep
                    slots[j] = None
            while prefix_end in done and not complete():  # grow the finished prefix
                prefix_steps += len(done[prefix_end])
                prefix_end += 1
            if not complete():  # keep every env busy until the prefix is long enough
                for j in range(num_envs):
                    if slots[j] is None and (num_episodes is None or next_index < num_episodes):
                        start(j)
    finally:
        for env in envs:
            env.close()
    return [done[i] for i in range(prefix_end)]
