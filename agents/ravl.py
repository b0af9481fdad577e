"""Agent presets of the paper's table 8, as configurations of the one SAC module.

* SAC (truncated horizon): N = 2, eta = 0 (clipped double-Q).
* RAVL: N > 2 critics with the EDAC diversity weight eta > 0, trained on model-based rollouts
  (`agents.mbpo`); on D4RL the paper uses N in {10, 50}, eta in {1, 10, 100} (its table 5).
SAC-OraclePatch is SAC plus the value-patch hook of `agents.oracle_patch`.
"""

from __future__ import annotations

from .sac import SACConfig


def sac_config(obs_dim: int, act_dim: int, **kw) -> SACConfig:
    """SAC with clipped double-Q (N = 2, eta = 0); other fields as SACConfig (table 6 defaults)."""
    return SACConfig(obs_dim=obs_dim, act_dim=act_dim, num_critics=2, eta=0.0, **kw)


def ravl_config(obs_dim: int, act_dim: int, num_critics: int = 10, eta: float = 1.0, **kw) -> SACConfig:
    """RAVL's learner: EDAC (N critics, diversity weight eta) on rollouts."""
    if num_critics < 2:
        raise ValueError(f"RAVL needs an ensemble of num_critics >= 2, got {num_critics}")
    return SACConfig(obs_dim=obs_dim, act_dim=act_dim, num_critics=num_critics, eta=eta, **kw)
