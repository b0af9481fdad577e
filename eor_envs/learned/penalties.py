"""Reward penalties from ensemble uncertainty, as pure functions, and the registry that names them.

A penalty is `f(means, stds) -> [n]`, where `means` and `stds` are the members' predicted Gaussian
means and standard deviations, both [E, n, d] torch tensors over the full target (next observation
and reward: d = obs_dim + 1). The model env's reward is `r - penalty_coef * f(means, stds)`.

* ``"mopo"`` (Yu et al. 2020): max over members of the L2 norm of the predicted std (the
  aleatoric uncertainty), reward dimension included, as in MOPO's and OfflineRL-Kit's code.
* ``"disagreement"``: the L2 norm over dimensions of the std across members of the means
  (epistemic uncertainty; the "ensemble variance" family of MOReL / Lu et al. 2022).

Add one with :func:`register_penalty`; it can then be named in `penalty=` of the model envs.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

Penalty = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]

_PENALTIES: dict[str, Penalty] = {}


def register_penalty(name: str, fn: Penalty | None = None):
    """Register `fn` under `name` (usable as a decorator). Re-registering a name is an error."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a penalty's name must be a non-empty string, got {name!r}")

    def add(f: Penalty) -> Penalty:
        if not callable(f):
            raise ValueError(f"penalty {name!r} must be callable, got {f!r}")
        if name in _PENALTIES:
            raise ValueError(f"a penalty named {name!r} is already registered")
        _PENALTIES[name] = f
        return f
    return add if fn is None else add(fn)


def get_penalty(name: str) -> Penalty:
    if not isinstance(name, str):  # (a list is unhashable: a TypeError, not this message)
        raise ValueError(f"a penalty is named by a string; registered: {sorted(_PENALTIES)}; got {name!r}")
    if name not in _PENALTIES:
        raise ValueError(f"unknown penalty {name!r}; registered: {sorted(_PENALTIES)}")
    return _PENALTIES[name]


def available_penalties() -> list[str]:
    return sorted(_PENALTIES)


@register_penalty("mopo")
def mopo_penalty(means: torch.Tensor, stds: torch.Tensor) -> torch.Tensor:
    """max_i || sigma_i(s, a) ||_2 over the members i (MOPO's max-aleatoric penalty)."""
    return torch.linalg.vector_norm(stds, dim=-1).amax(dim=0)


@register_penalty("disagreement")
def disagreement_penalty(means: torch.Tensor, stds: torch.Tensor) -> torch.Tensor:
    """|| std_i mu_i(s, a) ||_2: the spread of the members' means (population std over members)."""
    return torch.linalg.vector_norm(means.std(dim=0, correction=0), dim=-1)
