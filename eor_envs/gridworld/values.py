"""True values and reference scores of the grid world, computed under the true dynamics.

`policy_value` / `policy_q_value` evaluate any batched policy (deterministic or stochastic) by
batched Monte Carlo. Rewards lie in (0, 1], so truncating the discounted sum after T steps leaves
a tail below gamma^T / (1 - gamma); T is chosen so that this bound is below `tail_tol`.
These are what SAC-OraclePatch patches in and what the Q-error diagnostics compare against.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..rollout import check_count
from .core import (
    DEFAULT_PARAMS,
    GridWorldParams,
    optimal_actions,
    reward,
    sample_starts,
    step,
    validate_actions,
    validate_states,
)

# obs [n, 2] -> actions [n, 2], or (actions [n, 2], bonus [n]) for a soft value (see policy_value)
Policy = Callable[[np.ndarray], "np.ndarray | tuple[np.ndarray, np.ndarray]"]


def horizon_for_tolerance(gamma: float, tail_tol: float) -> int:
    """Smallest T with gamma^T / (1 - gamma) <= tail_tol (the bound on the truncated tail)."""
    if not 0.0 < gamma < 1.0 or tail_tol <= 0:
        raise ValueError(f"need 0 < gamma < 1 and tail_tol > 0, got gamma={gamma}, tail_tol={tail_tol}")
    return max(1, math.ceil(math.log(tail_tol * (1.0 - gamma)) / math.log(gamma)))


def policy_value(policy: Policy, states, params: GridWorldParams = DEFAULT_PARAMS, gamma: float | None = None,
                 tail_tol: float = 1e-3, samples: int = 1) -> np.ndarray:
    """V^pi(s) for each row of `states` [n, 2] -> [n].

    `samples` independent rollouts per state are averaged (use 1 for a deterministic policy).
    The truncation error is below `tail_tol`; the Monte Carlo error of a stochastic policy is the
    caller's to control with `samples`.
    A policy that returns (actions, bonus) has each step's bonus added to that step's reward: with
    bonus = -alpha log pi(a|s) this is SAC's soft (entropy-augmented) value, the quantity its critic
    estimates. The tail bound then assumes |reward + bonus| <= 1 per step.
    """
    gamma = params.gamma if gamma is None else gamma
    s = np.repeat(validate_states(states), check_count(samples, "samples"), axis=0)
    horizon = horizon_for_tolerance(gamma, tail_tol)
    total = np.zeros(len(s))
    discount = 1.0
    for _ in range(horizon):
        total += discount * reward(s, params)
        out = policy(s)
        if isinstance(out, tuple):
            out, bonus = out
            total += discount * np.asarray(bonus, dtype=np.float64)
        s = step(s, _policy_actions(out, len(s)), params)
        discount *= gamma
    return total.reshape(-1, samples).mean(axis=1)


def policy_q_value(policy: Policy, states, actions, params: GridWorldParams = DEFAULT_PARAMS,
                   gamma: float | None = None, tail_tol: float = 1e-3, samples: int = 1) -> np.ndarray:
    """Q^pi(s, a) = R(s) + gamma V^pi(s + clip(a)). states, actions: [n, 2] -> [n]."""
    gamma = params.gamma if gamma is None else gamma
    s = validate_states(states)
    a = validate_actions(actions, len(s))
    return reward(s, params) + gamma * policy_value(policy, step(s, a, params), params, gamma, tail_tol, samples)


def optimal_policy(obs: np.ndarray, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """The closed-form optimal policy a* = clip(g - s, -1, 1) as a batched policy."""
    return optimal_actions(np.asarray(obs, dtype=np.float64), params)


def undiscounted_return(policy: Policy, starts: np.ndarray, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """Evaluation return sum_{t<H} R(s_t) from each start [n, 2] -> [n] (the GridWorld-v0 return)."""
    s = validate_states(starts)
    total = np.zeros(len(s))
    for _ in range(params.horizon):
        total += reward(s, params)
        s = step(s, _policy_actions(policy(s), len(s)), params)
    return total


def _policy_actions(out, n: int) -> np.ndarray:
    """A policy's output as float64 actions [n, 2], checked every step as the envs check theirs (a wrong shape would
    be a bare broadcast error, NaN a silent NaN value, bools 0/1 steps)."""
    try:
        return validate_actions(out, n)
    except ValueError as err:
        raise ValueError(f"the policy returned bad actions: {err}") from None


REFERENCE_EPISODES = 1_000_000  # episodes behind OPTIMAL_RETURN and RANDOM_RETURN


def estimate_reference_returns(num: int = REFERENCE_EPISODES, seed: int = 0,
                               params: GridWorldParams = DEFAULT_PARAMS) -> dict[str, tuple[float, float]]:
    """(mean, standard error) of the H-step return from mu0 for the optimal and uniform-random policies.

    This is how the constants below were computed: `estimate_reference_returns()` (1e6 episodes each).
    """
    rng = np.random.default_rng(seed)
    starts = sample_starts(rng, num, params)
    out = {}
    for name, pol in (("optimal", lambda s: optimal_actions(s, params)),
                      ("random", lambda s: rng.uniform(-params.max_step, params.max_step, size=s.shape))):
        r = undiscounted_return(pol, starts, params)
        out[name] = (float(r.mean()), float(r.std(ddof=1) / math.sqrt(num)))
    return out


# Computed by `estimate_reference_returns()` (1e6 episodes, seed 0) for the default parameters; the
# test suite recomputes them independently and checks agreement within the Monte Carlo error.
OPTIMAL_RETURN = 22.7464  # standard error 0.0011
RANDOM_RETURN = 0.02659  # standard error 0.0003


def normalized_score(returns, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """100 * (R - R_random) / (R_optimal - R_random) on GridWorld-v0 (default parameters only)."""
    if params != DEFAULT_PARAMS:
        raise ValueError("reference returns are stored for the default GridWorldParams only; "
                         "use estimate_reference_returns(params=...) for others")
    r = np.asarray(returns, dtype=np.float64)
    return 100.0 * (r - RANDOM_RETURN) / (OPTIMAL_RETURN - RANDOM_RETURN)
