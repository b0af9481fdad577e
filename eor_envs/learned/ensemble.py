"""The probabilistic dynamics ensemble (Chua et al. 2018), as used by MOPO, MOBILE and RAVL.

Each of `num_members` Gaussian members maps a standardized (observation, action) to the mean and
log-variance of (next_observation - observation, reward). All members are evaluated with one
batched matmul per layer: weights are stacked on a leading member axis ([E, in, out]).

The log-variance is squashed between learnable soft bounds (PETS): logvar = max - softplus(max - raw),
then min + softplus(logvar - min). The bounds are shared by the members and trained with a small
penalty that keeps them tight (see :func:`eor_envs.learned.training.nll_loss`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..hardware import warn_if_bf16_emulated


@dataclass(frozen=True)
class EnsembleConfig:
    """Shape of the ensemble; the defaults are the standard MOPO/MOBILE/RAVL model."""

    obs_dim: int
    act_dim: int
    num_members: int = 7
    num_elites: int = 5
    hidden: tuple[int, ...] = (200, 200, 200, 200)
    # One weight decay per linear layer (hidden layers then output), as in MBPO/MOPO.
    weight_decays: tuple[float, ...] = (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4)
    init_max_logvar: float = 0.5
    init_min_logvar: float = -10.0

    def __post_init__(self):
        if self.obs_dim < 1 or self.act_dim < 1:
            raise ValueError(f"obs_dim and act_dim must be >= 1, got {self.obs_dim}, {self.act_dim}")
        if not 1 <= self.num_elites <= self.num_members:
            raise ValueError(f"need 1 <= num_elites <= num_members, got {self.num_elites}, {self.num_members}")
        if len(self.hidden) < 1 or min(self.hidden) < 1:
            raise ValueError(f"hidden must be a non-empty tuple of positive widths, got {self.hidden}")
        if len(self.weight_decays) != len(self.hidden) + 1:
            raise ValueError(f"weight_decays needs one entry per layer ({len(self.hidden) + 1}), "
                             f"got {len(self.weight_decays)}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "weight_decays", tuple(float(w) for w in self.weight_decays))

    @property
    def input_dim(self) -> int:
        return self.obs_dim + self.act_dim

    @property
    def target_dim(self) -> int:
        """Targets are (delta observation, reward): obs_dim + 1 values."""
        return self.obs_dim + 1

    def to_dict(self) -> dict:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "num_members": self.num_members,
                "num_elites": self.num_elites, "hidden": list(self.hidden),
                "weight_decays": list(self.weight_decays), "init_max_logvar": self.init_max_logvar,
                "init_min_logvar": self.init_min_logvar}

    @classmethod
    def from_dict(cls, d: dict) -> EnsembleConfig:
        d = dict(d)
        d["hidden"], d["weight_decays"] = tuple(d["hidden"]), tuple(d["weight_decays"])
        return cls(**d)


class EnsembleLinear(nn.Module):
    """`num_members` independent linear layers applied as one batched matmul: [E, n, in] -> [E, n, out]."""

    def __init__(self, num_members: int, in_dim: int, out_dim: int, weight_decay: float,
                 generator: torch.Generator | None = None):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(num_members, in_dim, out_dim))
        self.bias = nn.Parameter(torch.zeros(num_members, 1, out_dim))
        self.weight_decay = float(weight_decay)
        # Truncated normal with std 1/(2 sqrt(in)), the MBPO initialisation.
        std = 1.0 / (2.0 * in_dim ** 0.5)
        nn.init.trunc_normal_(self.weight, std=std, a=-2 * std, b=2 * std, generator=generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # x is [E, n, in] (one batch per member) or [n, in] (the same inputs for every member).
        # bmm then an in-place bias add: measured faster than baddbmm, which first copies the
        # broadcast bias into the output.
        out = torch.matmul(x, self.weight) if x.dim() == 2 else torch.bmm(x, self.weight)
        return out.add_(self.bias)

    def decay_loss(self) -> torch.Tensor:
        return self.weight_decay * 0.5 * (self.weight ** 2).sum()


class GaussianEnsemble(nn.Module):
    """The ensemble network with its input standardizer (stored as buffers, so it is saved with it)."""

    def __init__(self, config: EnsembleConfig, seed: int = 0):
        super().__init__()
        self.config = config
        gen = torch.Generator().manual_seed(int(seed))
        dims = (config.input_dim, *config.hidden, 2 * config.target_dim)
        self.layers = nn.ModuleList(
            EnsembleLinear(config.num_members, dims[i], dims[i + 1], config.weight_decays[i], gen)
            for i in range(len(dims) - 1))
        d = config.target_dim
        self.max_logvar = nn.Parameter(torch.full((d,), config.init_max_logvar))
        self.min_logvar = nn.Parameter(torch.full((d,), config.init_min_logvar))
        self.register_buffer("input_mean", torch.zeros(config.input_dim))
        self.register_buffer("input_std", torch.ones(config.input_dim))
        self.register_buffer("elites", torch.arange(config.num_elites, dtype=torch.long))

    def set_standardizer(self, inputs: torch.Tensor) -> None:
        """Fit the input standardizer on training inputs [n, input_dim] (constant columns get std 1)."""
        mean, std = inputs.mean(0), inputs.std(0)
        std = torch.where(std < 1e-12, torch.ones_like(std), std)
        self.input_mean.copy_(mean)
        self.input_std.copy_(std)

    def set_elites(self, elites) -> None:
        e = np.asarray(elites.cpu() if isinstance(elites, torch.Tensor) else elites)
        m = self.config.num_members
        if (e.dtype.kind not in "iu" or e.shape != (self.config.num_elites,) or len(set(e.tolist())) != len(e)
                or (len(e) and not (0 <= e.min() and e.max() < m))):  # (-1 would index the last member)
            raise ValueError(f"elites must be {self.config.num_elites} distinct member indices in [0, {m}), "
                             f"got {e.tolist()}")
        self.elites.copy_(torch.as_tensor(e, dtype=torch.long))

    def _bound_logvar(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        d = self.config.target_dim
        mean, logvar = out[..., :d], out[..., d:]
        max_lv, min_lv = self.max_logvar.float(), self.min_logvar.float()
        logvar = max_lv - F.softplus(max_lv - logvar)
        logvar = min_lv + F.softplus(logvar - min_lv)
        return mean, logvar

    def forward(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, logvar) of the targets, each [E, n, target_dim], for raw (unstandardized) inputs.

        `inputs` is [n, input_dim] (shared by all members) or [E, n, input_dim]. The layers run in
        the dtype of their weights (fp32 or bf16); the outputs are always float32.
        """
        x = (inputs - self.input_mean) / self.input_std
        x = x.to(self.layers[0].weight.dtype)
        inplace = not torch.is_grad_enabled()  # no autograd graph: reuse each layer's output buffer
        for layer in self.layers[:-1]:
            x = F.silu(layer(x), inplace=inplace)
        return self._bound_logvar(self.layers[-1](x).float())

    def decay_loss(self) -> torch.Tensor:
        return sum(layer.decay_loss() for layer in self.layers)

    def member_parameters(self) -> list[torch.Tensor]:
        """The tensors with a leading member axis (what a per-member best snapshot must copy)."""
        return [p for layer in self.layers for p in (layer.weight, layer.bias)]

    def flops_per_sample(self) -> int:
        """Multiply-add FLOPs (2 per MAC) of one forward of every member on one input."""
        dims = (self.config.input_dim, *self.config.hidden, 2 * self.config.target_dim)
        return 2 * self.config.num_members * sum(a * b for a, b in zip(dims[:-1], dims[1:], strict=True))


def _fused_linear_available(dtype: torch.dtype = torch.float32) -> bool:
    """Whether oneDNN's fused linear + SiLU runs here in `dtype` (bf16 needs native bf16: on an AVX2 CPU oneDNN
    cannot build the primitive and raises)."""
    try:
        op = torch.ops.mkldnn._linear_pointwise
        x, w, b = torch.ones(2, 3, dtype=dtype), torch.ones(4, 3, dtype=dtype), torch.zeros(4, dtype=dtype)
        return torch.allclose(op(x, w, b, "swish", [], "").float(), F.silu(F.linear(x, w, b)).float())
    except (AttributeError, RuntimeError):
        return False


class InferenceForward:
    """`model.forward` for inference, in a given dtype, with each layer's bias and SiLU fused into its
    matmul by oneDNN (`torch.ops.mkldnn._linear_pointwise`, the kernel torch.compile uses on CPU).

    Elementwise passes over the [E, n, 200] activations (bias add, SiLU) cost as much as the matmuls
    on CPU; fusing them was measured 1.4x (fp32) to 1.8x (bf16) faster than batched bmm + add + SiLU.
    One linear per member and layer, on weights transposed once here. Falls back to the model's own
    forward where that op is missing. Outputs match `model.forward` to float rounding.

    A snapshot of `model` as it is when built (weights, standardizer, bounds; the dynamics copy the elites
    likewise): later edits to the model reach neither path, rather than the fused path's copied weights
    meeting a live standardizer.
    """

    def __init__(self, model: GaussianEnsemble, dtype: torch.dtype = torch.float32):
        model = copy.deepcopy(model)
        self.model, self.dtype = model, dtype
        if dtype == torch.bfloat16:
            warn_if_bf16_emulated(next(model.parameters()).device, "a learned model with dtype='bfloat16'")
        self.fused = _fused_linear_available(dtype)
        with torch.no_grad():
            self.weights = [[layer.weight[e].t().contiguous().to(dtype) for e in range(model.config.num_members)]
                            for layer in model.layers]
            self.biases = [[layer.bias[e, 0].contiguous().to(dtype) for e in range(model.config.num_members)]
                           for layer in model.layers]
        if not self.fused and dtype != torch.float32:
            for layer in self.model.layers:
                layer.to(dtype)

    @torch.inference_mode()
    def __call__(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.fused:
            return self.model(inputs)
        m = self.model
        x = ((inputs - m.input_mean) / m.input_std).to(self.dtype)
        op, last = torch.ops.mkldnn._linear_pointwise, len(self.weights) - 1
        outs = []
        for e in range(m.config.num_members):
            h = x
            for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
                h = op(h, w[e], b[e], "none" if i == last else "swish", [], "")
            outs.append(h)
        return m._bound_logvar(torch.stack(outs).float())
