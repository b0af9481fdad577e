"""A trained ensemble as a :class:`~eor_envs.rollout.BatchedDynamics` (state = observation).

One step, for observations s [n, obs_dim] and actions a [n, act_dim] (MOPO / OfflineRL-Kit):
  1. every member i predicts mean_i and logvar_i of (s' - s, r); std_i = exp(logvar_i / 2);
  2. each row picks one elite uniformly (`rng.integers`), then draws noise ~ N(0, 1) of size
     [n, obs_dim + 1] (`rng.standard_normal`, float32), in that order, from the env's seeded
     Generator, so seeded rollouts are reproducible; (s', r) = (s, 0) + mean_e + std_e * noise
     (the network runs in float32 or bf16; s + delta is added in float64);
  3. terminated = the task's `termination_from_obs(s')`;
  4. reward = r - penalty_coef * penalty(means, stds) when a penalty is named (see :mod:`.penalties`).

`info` carries `unpenalized_reward` [n], `penalty` [n] (zeros when no penalty is named),
`member_means` [n, E, obs_dim + 1] float32 (each member's predicted mean of (s', r)), `elite` [n]
(the member sampled) and `diverged` [n] (a non-finite prediction: that row terminates with its state
kept and reward 0, as the oracle does). Rows are evaluated in chunks to bound memory.

`deterministic=True` replaces step 2 by the average of the elites' means (no randomness drawn):
a diagnostic mode, not the MOPO model.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch

from ..rollout import check_count, real_array, require_finite
from .ensemble import GaussianEnsemble, InferenceForward
from .penalties import get_penalty

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


class LearnedModelDynamics:
    """Batched k-step dynamics of a learned ensemble (see the module docstring for one step)."""

    def __init__(self, model: GaussianEnsemble, termination_fn: Callable[[np.ndarray], np.ndarray],
                 penalty: str | None = None, penalty_coef: float | None = None, dtype: str = "float32",
                 observe_fn: Callable[[np.ndarray, np.ndarray, int], np.ndarray] | None = None,
                 chunk_size: int = 4096, deterministic: bool = False):
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
        if penalty is None and penalty_coef is not None:  # it would be silently ignored: a MOPO run without MOPO
            raise ValueError(f"penalty_coef={penalty_coef!r} has no effect without a penalty: name one "
                             "(penalty='mopo' or 'disagreement') or leave penalty_coef unset")
        penalty_coef = 1.0 if penalty_coef is None else penalty_coef  # lambda = 1 when a penalty is named
        if (isinstance(penalty_coef, bool) or not isinstance(penalty_coef, int | float | np.integer | np.floating)
                or not np.isfinite(penalty_coef) or penalty_coef < 0):  # a negative one would reward uncertainty
            raise ValueError(f"penalty_coef must be a finite number >= 0, got {penalty_coef!r}")
        chunk_size = check_count(chunk_size, "chunk_size")
        if not isinstance(deterministic, bool | np.bool_):  # bool("no") is True: the diagnostic mode by accident
            raise ValueError(f"deterministic must be True or False, got {deterministic!r}")
        self.model = model.eval()
        # Low precision for the matmuls only; the standardizer and log-variance bounds stay fp32.
        self.forward = InferenceForward(model, DTYPES[dtype])
        cfg = model.config
        self.obs_dim, self.act_dim = cfg.obs_dim, cfg.act_dim
        self.num_members = cfg.num_members
        self.elites = model.elites.numpy().copy()
        self.termination_fn = termination_fn
        self.observe_fn = observe_fn
        self.penalty_name = penalty
        self.penalty_fn = None if penalty is None else get_penalty(penalty)
        self.penalty_coef = float(penalty_coef)
        self.chunk_size = chunk_size
        self.dtype = dtype
        self.deterministic = bool(deterministic)  # (np.bool_ to bool)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.obs_dim,), dtype=np.float64)
        # All eor MuJoCo tasks have ctrlrange [-1, 1]; MuJoCo clips controls to it, and so does this.
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.act_dim,), dtype=np.float32)

    def validate_actions(self, actions, num: int) -> np.ndarray:
        a = real_array(actions, "actions", np.float64)
        if a.shape != (num, self.act_dim):
            raise ValueError(f"actions must have shape [{num}, {self.act_dim}], got {a.shape}")
        require_finite(a, "actions")
        return np.clip(a, self.single_action_space.low, self.single_action_space.high)

    def states_from_options(self, options: dict, num: int) -> np.ndarray | None:
        """`{"observations" or "states": [n, obs_dim]}` (state = observation here), or the oracle's
        `{"qpos", "qvel"}` (observed with the task), so that oracle and model envs share start states."""
        key = next((k for k in ("observations", "states") if k in options), None)
        if key is not None:
            if given := [k for k in ("observations", "states", "qpos", "qvel") if k in options and k != key]:
                raise ValueError(f"reset options give the start states twice ({key!r} and {given}): give either "
                                 "'observations' or both 'qpos' and 'qvel'")
            obs = real_array(options.pop(key), key, np.float64)
        elif "qpos" in options and "qvel" in options and self.observe_fn is not None:
            obs = self.observe_fn(options.pop("qpos"), options.pop("qvel"), num)  # checks their shapes, finiteness
        elif ("qpos" in options) != ("qvel" in options):
            raise ValueError("reset options must give both qpos and qvel, or neither")
        else:
            return None
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        if obs.shape != (num, self.obs_dim):
            raise ValueError(f"start observations must have shape [{num}, {self.obs_dim}], got {obs.shape}")
        require_finite(obs, "start observations")
        return obs

    def observe(self, states: np.ndarray) -> np.ndarray:
        return states

    @torch.inference_mode()
    def predict_deltas(self, obs: np.ndarray, actions: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Members' (means, stds) of the targets (s' - s, r), each [E, n, obs_dim + 1] float32."""
        x = torch.from_numpy(np.concatenate([obs, actions], axis=1).astype(np.float32))
        means, stds = [], []
        for start in range(0, len(x), self.chunk_size):
            mean, logvar = self.forward(x[start:start + self.chunk_size])
            means.append(mean)
            stds.append(torch.exp(0.5 * logvar))
        return torch.cat(means, dim=1), torch.cat(stds, dim=1)

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Members' (means, stds) of (s', r), each [E, n, obs_dim + 1] float32."""
        deltas, stds = self.predict_deltas(obs, actions)
        return self._add_obs(deltas, obs), stds

    def _add_obs(self, deltas: torch.Tensor, obs: np.ndarray) -> torch.Tensor:
        means = deltas.clone()
        means[..., :self.obs_dim] += torch.from_numpy(np.asarray(obs, dtype=np.float32))
        return means

    def step(self, states, actions, rng: np.random.Generator):
        n = len(states)
        deltas, stds = self.predict_deltas(states, actions)
        if self.deterministic:
            elite = np.full(n, -1)
            sample = deltas[torch.from_numpy(self.elites)].mean(dim=0)
        else:
            elite = self.elites[rng.integers(0, len(self.elites), size=n)]
            noise = torch.from_numpy(rng.standard_normal((n, self.obs_dim + 1), dtype=np.float32))
            rows = torch.arange(n)
            sample = deltas[elite, rows] + stds[elite, rows] * noise
        sample = sample.double().numpy()
        # s' = s + delta in float64: the state keeps its precision (no float32 round trip per step).
        next_obs = np.asarray(states, dtype=np.float64) + sample[:, :self.obs_dim]
        reward = sample[:, self.obs_dim]
        means = self._add_obs(deltas, states)
        if self.penalty_fn is None:
            penalty = np.zeros(n)
            penalized = reward.copy()  # not the info's array: a caller scaling its rewards in place must not edit it
        else:
            penalty = self.penalty_fn(means, stds)
            if not isinstance(penalty, torch.Tensor) or tuple(penalty.shape) != (n,):
                raise ValueError(f"penalty {self.penalty_name!r} must return a tensor of shape [{n}] (one value per "
                                 f"env), got {type(penalty).__name__} of shape {tuple(getattr(penalty, 'shape', ()))}")
            penalty = penalty.double().numpy()
            penalized = reward - self.penalty_coef * penalty
        terminated = np.asarray(self.termination_fn(next_obs), dtype=bool)
        # As the oracle does with a diverged simulation: a non-finite prediction ends the rollout, keeps the
        # state and gives reward 0, so no NaN reaches a replay buffer.
        diverged = ~(np.isfinite(next_obs).all(axis=1) & np.isfinite(reward) & np.isfinite(penalty))
        if diverged.any():
            next_obs[diverged] = np.asarray(states, dtype=np.float64)[diverged]
            reward, penalty, penalized = (np.where(diverged, 0.0, x) for x in (reward, penalty, penalized))
            terminated = terminated | diverged
        info = {"unpenalized_reward": reward, "penalty": penalty, "diverged": diverged,
                "member_means": means.permute(1, 0, 2).numpy(), "elite": elite}
        return next_obs, penalized, terminated, info

    def edge_of_reach(self, next_states, k, starts):
        return None  # unknown for learned dynamics

    def flops_per_step(self, n: int) -> int:
        return self.model.flops_per_sample() * n
