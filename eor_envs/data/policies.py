"""Behaviour policies that datasets are collected with, all in the batched `sample(obs, rngs)` form.

* :class:`UniformRandomPolicy` — uniform actions over the action box (D4RL's "random").
* :class:`GridNoisyOptimalPolicy` — the grid world's closed-form optimal action plus Gaussian noise.
* :class:`ActorPolicy` — a shipped SAC actor (`datasets/policies/<task>/actor_<step>.pt`, written by
  `agents.online`), sampled from its tanh-Gaussian or, with `stochastic=False`, its mean action.

Noise for row j is drawn from `rngs[j]` (the episode's own generator): see :mod:`.collect`.
torch is imported only when an actor is loaded.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from ..gridworld import DEFAULT_PARAMS, optimal_policy

ACTOR_FORMAT = "eor-actor-v1"


class UniformRandomPolicy:
    def __init__(self, action_space: gym.spaces.Box):
        self.low, self.high = action_space.low.astype(np.float64), action_space.high.astype(np.float64)
        self.dtype = action_space.dtype

    def sample(self, obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        return np.stack([rng.uniform(self.low, self.high) for rng in rngs]).astype(self.dtype)


class GridNoisyOptimalPolicy:
    """a = clip(a* + N(0, sigma^2 I), -1, 1) with a* = clip(g - s, -1, 1), the grid world's optimal action."""

    def __init__(self, sigma: float = 1.0):
        if sigma < 0:
            raise ValueError(f"sigma must be >= 0, got {sigma}")
        self.sigma = float(sigma)

    def sample(self, obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        noise = np.stack([rng.standard_normal(obs.shape[1]) for rng in rngs]) * self.sigma
        m = DEFAULT_PARAMS.max_step
        return np.clip(optimal_policy(obs) + noise, -m, m).astype(np.float32)


def load_actor_file(path: str | Path) -> dict:
    """Read a shipped policy file and check its format (torch.load of plain tensors only)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no policy file at {path}; was it shipped under datasets/policies/?")
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 (truncated, not torch's, or pickled objects beyond plain tensors)
        raise ValueError(f"{path} is not a readable {ACTOR_FORMAT} policy file (truncated, not a torch file, or "
                         f"holding more than plain tensors: {type(err).__name__})") from err
    if not isinstance(doc, dict) or doc.get("format") != ACTOR_FORMAT:
        raise ValueError(f"{path} is not an {ACTOR_FORMAT} policy file")
    return doc


class ActorPolicy:
    """A shipped tanh-Gaussian SAC actor (`agents.common.TanhGaussianActor`), batched, on one CPU thread."""

    def __init__(self, path: str | Path, stochastic: bool = True):
        import torch

        from agents.common import TanhGaussianActor

        doc = load_actor_file(path)
        # `step`: the training step of a shipped checkpoint; `eor train`'s policy.pt has none
        self.path, self.stochastic = Path(path), bool(stochastic)
        self.step = int(doc["step"]) if doc.get("step") is not None else None
        self.obs_dim, self.act_dim = int(doc["obs_dim"]), int(doc["act_dim"])
        self.actor = TanhGaussianActor(self.obs_dim, self.act_dim, int(doc["hidden"]), int(doc["layers"]),
                                       float(doc["max_action"]))
        self.actor.load_state_dict(doc["actor"])
        self.actor.eval()
        self._torch = torch

    def _mean_log_std(self, obs: np.ndarray):
        a = self.actor
        with self._torch.no_grad():
            h = a.trunk(self._torch.as_tensor(np.asarray(obs, dtype=np.float32)))
            log_std = a.log_std(h).clamp(a.LOG_STD_MIN, a.LOG_STD_MAX)
            return a.mu(h).double().numpy(), log_std.double().numpy()

    def sample(self, obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"observations must have shape [n, {self.obs_dim}], got {obs.shape}")
        mu, log_std = self._mean_log_std(obs)
        u = mu
        if self.stochastic:  # the actor's own sampling, tanh(mu + sigma eps), with the episode's noise
            eps = np.stack([rng.standard_normal(self.act_dim) for rng in rngs])
            u = mu + np.exp(log_std) * eps
        return (np.tanh(u) * self.actor.max_action).astype(np.float32)
