"""SAC-OraclePatch (paper section 5.3): Bellman targets at edge-of-reach next states use the TRUE
value of the current policy instead of the critic's estimate.

Cheaper scheme (a Monte Carlo value per minibatch would cost ~500 policy steps per update):
the true values of ALL edge-of-reach next states in the retained buffer are recomputed with the
current policy at the start of every epoch (after that epoch's rollouts are added) and, if
`MBPOConfig.patch_every` > 0, every `patch_every` updates. Between refreshes a patched value is
that of a policy at most `patch_every` (else `updates_per_epoch`) updates old.

What is patched in: V^pi(s') of the stochastic policy, one Monte Carlo rollout per state
(`samples`), truncated after T steps with T chosen so that the tail gamma^T/(1-gamma) <= tail_tol
(`eor_envs.gridworld.values.policy_value`). By default it is the plain (not entropy-augmented)
value, which the issue specifies; it differs from SAC's soft value by ~alpha H gamma/(1-gamma), signed (below).
`soft=True` patches the soft value sum_t gamma^t (r_t - alpha log pi(a_t|s_t)) with the
agent's alpha at the refresh, the quantity the critic estimates: needed when alpha stays large
(a fixed alpha of 0.1 with a positive entropy adds up to 0.1 log 4 / (1 - gamma) = 13.9 to the soft values, and
a plain patch then makes edge-of-reach states look that much worse than the rest; where the policy saturates the
entropy is very negative and the sign flips). The bonus has the entropy's sign: under
auto alpha the entropy is tuned to -2, the soft values lie *below* the plain ones, and a plain patch makes
edge-of-reach states look *better* than the critic's own targets elsewhere (a review measured plain 90.1 vs
soft 80.1 at the same states, SAC-OraclePatch k = 10 with 50 epochs kept, seed 0; 0 vs -207 at saturated far
states of an alpha-0.1 run): a small pull toward the edge in the default runs. Measured (docs/gridworld_study.md): where
the policy saturates (tanh of |u| >> 1) -alpha log pi dominates, and soft patches at k = 10 reached
-650; neither form stopped the policy from parking. Only transitions whose next state is
edge-of-reach (exact, `eor_envs.gridworld.core.edge_of_reach`, for the env's k and start box)
and not terminal are patched; all others keep SAC's own target.
"""

from __future__ import annotations

import numpy as np

from eor_envs.gridworld.core import GridWorldParams, edge_of_reach
from eor_envs.gridworld.values import policy_value


class OraclePatch:
    """Value-patch hook for :class:`agents.mbpo.MBPO` on the grid world."""

    fields = {"patch_mask": ((), bool), "patch_value": ((), np.float32)}

    def __init__(self, params: GridWorldParams, rollout_length: int, tail_tol: float = 0.5, samples: int = 1,
                 soft: bool = False):
        if rollout_length < 1 or tail_tol <= 0 or samples < 1:
            raise ValueError(f"invalid OraclePatch: k={rollout_length}, tail_tol={tail_tol}, samples={samples}")
        self.params, self.k, self.tail_tol, self.samples = params, int(rollout_length), tail_tol, int(samples)
        self.soft = bool(soft)

    def edge_mask(self, arrays: dict[str, np.ndarray]) -> np.ndarray:
        """Transitions whose next state is edge-of-reach and not terminal."""
        nxt = arrays["next_obs"].astype(np.float64)
        return edge_of_reach(nxt, self.k, self.params) & (arrays["done"] == 0)

    def refresh(self, arrays: dict[str, np.ndarray], agent) -> dict[str, float]:
        mask = self.edge_mask(arrays)
        arrays["patch_mask"][:] = mask
        arrays["patch_value"][:] = 0.0
        if mask.any():
            alpha = getattr(agent, "alpha", 0.0) if self.soft else 0.0
            alpha = float(alpha.detach() if hasattr(alpha, "detach") else alpha)  # a tensor for SAC

            def policy(s):
                if not self.soft:
                    return agent.act(s, deterministic=False)
                a, logp = agent.sample_with_log_prob(s)
                return a, -alpha * logp
            values = policy_value(policy, arrays["next_obs"][mask].astype(np.float64), self.params,
                                  tail_tol=self.tail_tol, samples=self.samples)
            arrays["patch_value"][mask] = values.astype(np.float32)
        return {"patched_share": float(mask.mean()), "patched_states": int(mask.sum()),
                "patched_value_mean": float(arrays["patch_value"][mask].mean()) if mask.any() else float("nan")}
