"""Neural network pieces shared by every agent: ensemble linear layers, the critic ensemble and
the tanh-Gaussian actor.

An ensemble of N MLPs is stored as weights [N, in, out] so that a forward pass is one batched
matmul per layer (`torch.baddbmm`) instead of N small ones; this is what makes N = 10 or 50
critics affordable (EDAC/CORL use the same layout).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class EnsembleLinear(nn.Module):
    """N independent linear layers: x [N, B, in] -> [N, B, out] in one batched matmul."""

    def __init__(self, in_features: int, out_features: int, ensemble_size: int):
        super().__init__()
        if min(in_features, out_features, ensemble_size) < 1:
            raise ValueError(f"EnsembleLinear sizes must be >= 1, got in={in_features}, out={out_features}, "
                             f"N={ensemble_size}")
        self.in_features, self.out_features, self.ensemble_size = in_features, out_features, ensemble_size
        self.weight = nn.Parameter(torch.empty(ensemble_size, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(ensemble_size, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        # The default init of nn.Linear, applied to each member separately.
        bound = 1.0 / math.sqrt(self.in_features)
        for i in range(self.ensemble_size):
            nn.init.kaiming_uniform_(self.weight[i].T, a=math.sqrt(5))  # [out, in] view, as nn.Linear
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}, N={self.ensemble_size}"


def ensemble_mlp(in_dim: int, out_dim: int, hidden: int, layers: int, ensemble_size: int) -> nn.Sequential:
    """`layers` hidden ReLU layers of width `hidden`, for N members at once."""
    if layers < 1 or hidden < 1:
        raise ValueError(f"need layers >= 1 and hidden >= 1, got layers={layers}, hidden={hidden}")
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [EnsembleLinear(d, hidden, ensemble_size), nn.ReLU()]
        d = hidden
    mods.append(EnsembleLinear(d, out_dim, ensemble_size))
    return nn.Sequential(*mods)


class CriticEnsemble(nn.Module):
    """N Q-functions Q_i(s, a). forward(obs [B, o], act [B, a] or [N, B, a]) -> [N, B]."""

    def __init__(self, obs_dim: int, act_dim: int, num_critics: int, hidden: int = 256, layers: int = 3,
                 corl_init: bool = False):
        super().__init__()
        self.num_critics = num_critics
        self.net = ensemble_mlp(obs_dim + act_dim, 1, hidden, layers, num_critics)
        if corl_init:  # CORL's EDAC: hidden biases 0.1
            for layer in self.net[:-1:2]:
                nn.init.constant_(layer.bias, 0.1)
        # EDAC/CORL's small final layer, so initial Q-values are near 0 across the ensemble. Only this part of
        # CORL's init: hidden biases keep PyTorch's default (CORL sets 0.1), and the actor's heads too.
        last = self.net[-1]
        nn.init.uniform_(last.weight, -3e-3, 3e-3)
        nn.init.uniform_(last.bias, -3e-3, 3e-3)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if act.dim() == 2:  # the same action for every member
            act = act.unsqueeze(0).expand(self.num_critics, -1, -1)
        obs = obs.unsqueeze(0).expand(self.num_critics, -1, -1)
        return self.net(torch.cat([obs, act], dim=-1)).squeeze(-1)


class TanhGaussianActor(nn.Module):
    """pi(a|s) = tanh(N(mu(s), sigma(s))), with the exact log-density of the squashed sample."""

    LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 256, layers: int = 3,
                 max_action: float = 1.0, corl_init: bool = False):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden, self.layers = obs_dim, act_dim, hidden, layers
        self.max_action = float(max_action)
        mods: list[nn.Module] = []
        d = obs_dim
        for _ in range(layers):
            mods += [nn.Linear(d, hidden), nn.ReLU()]
            d = hidden
        self.trunk = nn.Sequential(*mods)
        self.mu = nn.Linear(d, act_dim)
        self.log_std = nn.Linear(d, act_dim)
        if corl_init:  # CORL's EDAC: hidden biases 0.1; heads ~0, so mu ~ 0 and std ~ 1 at every state
            for layer in self.trunk[::2]:
                nn.init.constant_(layer.bias, 0.1)
            for head in (self.mu, self.log_std):
                nn.init.uniform_(head.weight, -1e-3, 1e-3)
                nn.init.uniform_(head.bias, -1e-3, 1e-3)

    def forward(self, obs: torch.Tensor, deterministic: bool = False, need_log_prob: bool = True,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(action [B, act_dim] in [-max_action, max_action], log pi(a|s) [B] or None)."""
        h = self.trunk(obs)
        mu = self.mu(h)
        log_std = self.log_std(h).clamp(self.LOG_STD_MIN, self.LOG_STD_MAX)
        std = log_std.exp()
        if deterministic:
            u = mu
        else:
            u = mu + std * torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        a = torch.tanh(u)
        log_prob = None
        if need_log_prob:
            # log N(u; mu, std) - sum log(1 - tanh(u)^2), the latter in the stable softplus form.
            normal = -0.5 * ((u - mu) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
            log_prob = (normal - 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))).sum(-1)
            log_prob = log_prob - self.act_dim * math.log(self.max_action)
        return a * self.max_action, log_prob

    def policy_file(self, **meta) -> dict:
        """This actor as an 'eor-actor-v1' file (what `eor evaluate` and the datasets' behaviour policies
        load): its weights, how to rebuild it, and `meta` (task, step, ...)."""
        return {"format": "eor-actor-v1", **meta, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "hidden": self.hidden, "layers": self.layers, "max_action": self.max_action,
                "actor": {k: v.detach().cpu().clone() for k, v in self.state_dict().items()}}
