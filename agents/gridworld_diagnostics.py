"""Diagnostics that measure the edge-of-reach effect on the grid world directly, each epoch:

* evaluation: return over H = 30 from fixed mu0 starts with the deterministic policy, normalized
  score, and the mean final state (where the policy heads);
* mean Q: the critics' mean estimate at buffer inputs (s, a) (the paper's figure 2f);
* edge share: the share of buffer next states that are edge-of-reach (exact labels);
* every `every` epochs, at up to `num_states` edge-of-reach and as many other buffer next states s',
  with a' the deterministic policy action: the Q error min_j Q_j(s', a') - Q^pi(s', a') (the value
  that enters the Bellman target, against the true value of the current deterministic policy,
  by Monte Carlo in the true dynamics) and the ensemble variance Var_j Q_j(s', a') (RAVL's effective
  penalty, figure 3). The per-state variances and the last rollouts are kept for figures 3 and 4.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from eor_envs.gridworld.core import GridWorldParams, edge_of_reach, reward, sample_starts, step
from eor_envs.gridworld.values import (
    OPTIMAL_RETURN,
    RANDOM_RETURN,
    estimate_reference_returns,
    policy_q_value,
    policy_value,
    undiscounted_return,
)
from eor_envs.gridworld.values import normalized_score as _normalized_score

from .common.seeding import derive_seed

DIAG_COLUMNS = ("q_err_edge", "q_err_other", "q_true_edge", "q_true_other", "var_edge", "var_other",
                "diag_edge_states")
# The same errors against the value the critic estimates: the soft (entropy-augmented) value of the stochastic
# policy, Q_soft(s', a') = R(s') + gamma E[V_soft(s' + a')] (grid world only; see `GridWorldDiagnostics`).
SOFT_COLUMNS = ("q_err_soft_edge", "q_err_soft_other", "q_true_soft_edge", "q_true_soft_other")
SOFT_SAMPLES = 4  # rollouts per state: a 256-state mean's Monte Carlo error ~0.15; ~2 s a diagnostic at width 64


def normalized_score(returns, params: GridWorldParams) -> np.ndarray:
    """The grid world's normalized score; a variant env with the default goal scores the same. For
    another goal (the study's goal-position factor) the optimal and random reference returns are
    estimated once from 200,000 mu0 episodes (standard error ~0.01, far below the differences reported)."""
    default = GridWorldParams(goal=params.goal)
    if default == GridWorldParams():
        return _normalized_score(returns, default)
    opt, rnd = _references(default)
    return 100.0 * (np.asarray(returns, dtype=np.float64) - rnd) / (opt - rnd)


def reference_returns(params: GridWorldParams) -> tuple[float, float]:
    """(optimal, random) returns over H from mu0 for `params`' goal: the constants at the paper's goal."""
    default = GridWorldParams(goal=params.goal)
    return (OPTIMAL_RETURN, RANDOM_RETURN) if default == GridWorldParams() else _references(default)


@lru_cache(maxsize=8)
def _references(params: GridWorldParams) -> tuple[float, float]:
    ref = estimate_reference_returns(num=200_000, seed=0, params=params)
    return ref["optimal"][0], ref["random"][0]


class GridWorldDiagnostics:
    """`on_epoch` callback for :meth:`agents.mbpo.MBPO.run`; histories go into `self.history`."""

    def __init__(self, params: GridWorldParams, rollout_length: int, seed: int = 0, eval_starts: int = 100,
                 num_states: int = 256, every: int = 5, tail_tol: float = 0.5):
        self.params, self.k, self.every, self.tail_tol = params, int(rollout_length), int(every), tail_tol
        self.seed = seed
        self.num_states = int(num_states)
        self.starts = sample_starts(np.random.default_rng(derive_seed(seed, "eval_starts")), eval_starts, params)
        self.rng = np.random.default_rng(derive_seed(seed, "diagnostics"))
        self.history: dict = {"diag_epochs": [], "var_edge": [], "var_other": [], "trajectories": {}}

    def evaluate(self, agent) -> dict[str, float]:
        returns = undiscounted_return(lambda s: agent.act(s), self.starts, self.params)
        s = self.starts.copy()
        for _ in range(self.params.horizon):
            s = s + np.clip(agent.act(s), -self.params.max_step, self.params.max_step)
        return {"return_mean": float(returns.mean()), "score": float(normalized_score(returns, self.params).mean()),
                "final_x": float(s[:, 0].mean()), "final_y": float(s[:, 1].mean())}

    def __call__(self, trainer, row: dict) -> dict:
        agent, arrays = trainer.agent, trainer.buffer.arrays()
        out = self.evaluate(agent)
        idx = self.rng.integers(0, len(arrays["obs"]), size=1024)
        out["q_mean"] = float(agent.q_values(arrays["obs"][idx], arrays["act"][idx]).mean())
        edge = edge_of_reach(arrays["next_obs"].astype(np.float64), self.k, self.params)
        out["edge_share_buffer"] = float(edge.mean())
        out.update(dict.fromkeys(DIAG_COLUMNS + SOFT_COLUMNS, float("nan")))
        epoch = int(row["epoch"])
        if self.every and (epoch % self.every == 0 or epoch == 1 or epoch == trainer.config.epochs):
            # The run's last epoch off the every-epoch grid is measured too, from a generator of its own: a run
            # later extended past it then draws the same numbers from self.rng as a run trained that far at once
            # (it also keeps that epoch's extra measurement, which the other has not).
            off_grid = epoch % self.every != 0 and epoch != 1
            rng = np.random.default_rng(derive_seed(self.seed, "last_epoch", epoch)) if off_grid else self.rng
            out.update(self.q_errors(agent, arrays["next_obs"], edge, epoch, rng))
            self.history["diag_epochs"].append(epoch)
            if trainer.last_trajectories is not None:
                self.history["trajectories"][epoch] = trainer.last_trajectories.copy()
        return out

    def q_errors(self, agent, next_obs: np.ndarray, edge: np.ndarray, epoch: int = 0,
                 rng: np.random.Generator | None = None) -> dict[str, float]:
        rng = self.rng if rng is None else rng
        res: dict[str, float] = {"diag_edge_states": int(min(edge.sum(), self.num_states))}
        for name, pool in (("edge", np.flatnonzero(edge)), ("other", np.flatnonzero(~edge))):
            if len(pool) == 0:
                res[f"q_err_{name}"] = res[f"q_true_{name}"] = res[f"var_{name}"] = float("nan")
                res[f"q_err_soft_{name}"] = res[f"q_true_soft_{name}"] = float("nan")
                self.history[f"var_{name}"].append(np.zeros(0, dtype=np.float32))
                continue
            pick = rng.choice(pool, size=min(self.num_states, len(pool)), replace=False)
            s = next_obs[pick].astype(np.float64)
            a = agent.act(s)
            qs = agent.q_values(s, a)  # [N, n]
            true = policy_q_value(lambda x: agent.act(x), s, a, self.params, tail_tol=self.tail_tol)
            var = qs.var(axis=0) if qs.shape[0] > 1 else np.zeros(qs.shape[1])
            res[f"q_err_{name}"] = float((qs.min(axis=0) - true).mean())
            res[f"q_true_{name}"] = float(true.mean())
            soft = self.soft_q_value(agent, s, a, epoch, name)
            res[f"q_err_soft_{name}"] = float((qs.min(axis=0) - soft).mean())
            res[f"q_true_soft_{name}"] = float(soft.mean())
            res[f"var_{name}"] = float(var.mean())
            self.history[f"var_{name}"].append(var.astype(np.float32))
        return res

    def soft_q_value(self, agent, s: np.ndarray, a: np.ndarray, epoch: int, pool: str) -> np.ndarray:
        """Q_soft(s, a) of the agent's stochastic policy: R(s) + gamma E[sum_t gamma^t (R(s_t) - alpha log pi)]
        from s + clip(a), `SOFT_SAMPLES` rollouts per state. The noise comes from a generator seeded per
        (seed, epoch, pool), so training's streams and this object's RNG are untouched and a resumed run
        repeats these numbers."""
        import torch

        if not hasattr(agent, "sample_with_log_prob"):
            return np.full(len(s), np.nan)
        gen = torch.Generator(device=getattr(agent, "device", "cpu"))
        gen.manual_seed(derive_seed(self.seed, "soft_values", epoch, pool))
        alpha = getattr(agent, "alpha", 0.0)
        alpha = float(alpha.detach()) if hasattr(alpha, "detach") else float(alpha)

        def policy(x):
            act, logp = agent.sample_with_log_prob(x, generator=gen)
            return act, -alpha * logp
        nxt = step(s, np.asarray(a, dtype=np.float64), self.params)
        v = policy_value(policy, nxt, self.params, tail_tol=self.tail_tol, samples=SOFT_SAMPLES)  # [n]
        return reward(s, self.params) + self.params.gamma * v
