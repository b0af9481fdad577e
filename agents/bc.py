"""Behaviour cloning (BC): the model-free floor of the paper's tables.

Reference: CORL's `any_percent_bc.py` (Tarasov et al. 2022), which RAVL's code base builds on: a
deterministic actor regressed onto the dataset's actions with the mean squared error, Adam 3e-4,
batch 256. Departures: no state standardization (CORL's `normalize=True` default standardizes
observations by the dataset's mean and std); the loss is the squared error summed over the action's
dimensions and averaged over the batch (CORL's `F.mse_loss` also averages over dimensions: a constant
factor act_dim, which Adam's scale-free step nearly cancels); the actor is eor's `TanhGaussianActor`
(its mean squashed by tanh is the policy; the log-std head is unused), so a BC policy file is the same
`eor-actor-v1` file as SAC's and `eor evaluate` loads either; its default depth is CORL's 2 x 256.

BC has the `update` / `act` / `state_dict` interface of `agents.sac.SAC`, so the offline loop of
`agents.mbpo` (with `env=None`, `real_ratio = 1`) trains it with the same logging and checkpoints.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import torch

from eor_envs.hardware import check_torch_device

from .common.checkpoint import refuse_config_changes
from .common.networks import TanhGaussianActor


@dataclass(frozen=True)
class BCConfig:
    obs_dim: int
    act_dim: int
    hidden: int = 256
    layers: int = 2
    lr: float = 3e-4
    batch_size: int = 256
    max_action: float = 1.0
    device: str = "cpu"

    def __post_init__(self):
        if self.obs_dim < 1 or self.act_dim < 1 or self.hidden < 1 or self.layers < 1:
            raise ValueError(f"invalid BCConfig: {self}")
        if self.lr <= 0 or self.batch_size < 1 or not self.max_action > 0:
            raise ValueError(f"invalid BCConfig: {self}")
        check_torch_device(self.device)


class BC:
    """pi(s) = max_action * tanh(mu(s)), trained by min E[(pi(s) - a)^2] over dataset pairs (s, a)."""

    def __init__(self, config: BCConfig, seed: int = 0):
        self.config = config
        torch.manual_seed(seed)  # the actor's initial weights
        self.actor = TanhGaussianActor(config.obs_dim, config.act_dim, config.hidden, config.layers,
                                       config.max_action).to(config.device)
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.num_updates = 0

    def loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        pred, _ = self.actor(batch["obs"], deterministic=True, need_log_prob=False)  # [B, act_dim]
        target = batch["act"].clamp(-self.config.max_action, self.config.max_action)  # [B, act_dim]
        return ((pred - target) ** 2).sum(-1).mean()

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        loss = self.loss(batch)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"BC loss is {loss.item()} at update {self.num_updates}")
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.num_updates += 1
        return {"bc_loss": float(loss.detach())}

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """[n, obs_dim] -> [n, act_dim] (a [obs_dim] input gives [act_dim]); BC is deterministic."""
        x = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.config.device)
        one = x.ndim == 1
        a, _ = self.actor(x[None] if one else x, deterministic=True, need_log_prob=False)
        a = a.cpu().numpy()
        return a[0] if one else a

    def policy_file(self, **meta) -> dict:
        """The policy as an 'eor-actor-v1' file, the same format as SAC's."""
        return self.actor.policy_file(**meta)

    def state_dict(self) -> dict:
        return {"config": asdict(self.config), "bc_actor": self.actor.state_dict(), "opt": self.opt.state_dict(),
                "num_updates": self.num_updates}

    def load_state_dict(self, state: dict) -> None:
        refuse_config_changes("BC config", state["config"], self.config, ignore=("device",))
        state = copy.deepcopy(state)  # the optimizer keeps loaded tensors: never share them
        self.actor.load_state_dict(state["bc_actor"])
        self.opt.load_state_dict(state["opt"])
        self.num_updates = int(state["num_updates"])
