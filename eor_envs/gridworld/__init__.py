"""The continuous 2D grid world of the RAVL paper's section 5: core functions, values, envs."""

from .core import (
    ACTION_DIM,
    DEFAULT_PARAMS,
    STATE_DIM,
    GridWorldParams,
    edge_of_reach,
    optimal_actions,
    reach_box,
    reachable_at,
    reward,
    sample_starts,
    step,
)
from .values import (
    OPTIMAL_RETURN,
    RANDOM_RETURN,
    normalized_score,
    optimal_policy,
    policy_q_value,
    policy_value,
)

__all__ = [
    "ACTION_DIM", "DEFAULT_PARAMS", "STATE_DIM", "GridWorldParams", "edge_of_reach", "optimal_actions",
    "reach_box", "reachable_at", "reward", "sample_starts", "step", "OPTIMAL_RETURN", "RANDOM_RETURN",
    "normalized_score", "optimal_policy", "policy_q_value", "policy_value",
]
