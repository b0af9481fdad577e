"""Pure batched NumPy core of the continuous 2D grid world (section 5 of the RAVL paper).

Everything here is a function of explicit arrays and a frozen :class:`GridWorldParams`; the
single env, the vector env and the truncated-rollout env are thin shells over these functions
(brax/jumanji style), so they cannot drift apart.

Semantics (paper section 5.1):
  * state s = (x, y) in R^2, unbounded; action a = (dx, dy); s' = s + clip(a, -1, 1).
    Actions outside [-1, 1]^2 are clipped per axis (not rejected); NaN/inf raise ValueError.
  * reward R(s, a) = exp(-0.5 ||s - g||^2) with g = (4, 8), evaluated at the state s in which
    the action is taken (so it does not depend on a).
  * start distribution mu0 = U([-2, 2]^2); evaluation horizon H = 30 (truncation only).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..rollout import check_count, real_array, require_finite

STATE_DIM = 2
ACTION_DIM = 2


@dataclass(frozen=True)
class GridWorldParams:
    """Parameters of the grid world; the defaults are the paper's."""

    goal: tuple[float, float] = (4.0, 8.0)
    start_low: tuple[float, float] = (-2.0, -2.0)
    start_high: tuple[float, float] = (2.0, 2.0)
    max_step: float = 1.0  # per-axis action bound
    horizon: int = 30  # evaluation horizon H
    gamma: float = 0.99
    goal_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        check_count(self.horizon, "horizon")  # an int: not True (1 step), "30" or 30.5
        numbers = (*self.goal, *self.start_low, *self.start_high, self.max_step, self.gamma)
        if len(self.goal) != 2 or len(self.start_low) != 2 or len(self.start_high) != 2:
            raise ValueError(f"goal, start_low and start_high must be 2-D points: {self}")
        if not np.isfinite(np.asarray(numbers, dtype=np.float64)).all():
            raise ValueError(f"GridWorldParams must be finite: {self}")
        for bad, rule, value in ((self.max_step <= 0, "max_step must be > 0", self.max_step),
                                 (self.horizon < 1, "horizon must be >= 1", self.horizon),
                                 (not 0.0 <= self.gamma < 1.0, "gamma must be in [0, 1)", self.gamma)):
            if bad:
                raise ValueError(f"{rule}, got {value}")
        if np.any(np.asarray(self.start_low) > np.asarray(self.start_high)):
            raise ValueError(f"start_low {self.start_low} must be <= start_high {self.start_high}")
        object.__setattr__(self, "goal_array", np.asarray(self.goal, dtype=np.float64))


DEFAULT_PARAMS = GridWorldParams()


def _validate(x, name: str, dim: int, num: int | None) -> np.ndarray:
    a = real_array(x, name, np.float64)
    if a.ndim != 2 or a.shape[1] != dim or (num is not None and a.shape[0] != num):
        raise ValueError(f"{name} must have shape [{num if num is not None else 'n'}, {dim}], got {a.shape}")
    require_finite(a, name)
    return a


def validate_actions(actions, num: int | None = None) -> np.ndarray:
    """Return `actions` as a float64 array of shape [num, 2]; raise ValueError on bad input."""
    return _validate(actions, "actions", ACTION_DIM, num)


def validate_states(states, num: int | None = None) -> np.ndarray:
    """Return `states` as a float64 array of shape [num, 2]; raise ValueError on bad input."""
    return _validate(states, "states", STATE_DIM, num)


def step(states: np.ndarray, actions: np.ndarray, params: GridWorldParams = DEFAULT_PARAMS,
         out: np.ndarray | None = None) -> np.ndarray:
    """s' = s + clip(a, -max_step, max_step). states, actions: [n, 2] float64 -> [n, 2]."""
    out = np.clip(actions, -params.max_step, params.max_step, out=out)
    return np.add(states, out, out=out)


def reward(states: np.ndarray, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """R(s, .) = exp(-0.5 ||s - g||^2). states: [..., 2] -> [...].

    Written per coordinate with in-place ops: a reduction over a length-2 last axis is ~10x slower
    in NumPy than two elementwise passes, and this is the hot path of every rollout step.
    """
    gx, gy = params.goal_array
    dx = states[..., 0] - gx
    dy = states[..., 1] - gy
    dx *= dx
    dy *= dy
    dx += dy
    dx *= -0.5
    return np.exp(dx, out=dx)


def sample_starts(rng: np.random.Generator, num: int, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """num states from mu0 = U([start_low, start_high]). -> [num, 2] float64."""
    return rng.uniform(params.start_low, params.start_high, size=(num, STATE_DIM))


def optimal_actions(states: np.ndarray, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """The optimal policy in closed form: a* = clip(g - s, -1, 1).

    Each axis moves toward g as fast as allowed, so at every step the state under this policy
    is componentwise at least as close to g as under any other policy; the reward decreases in
    the distance, hence this policy maximises every step's reward and so any (discounted) return.
    """
    return np.clip(params.goal_array - states, -params.max_step, params.max_step)


# ----------------------------------------------------------------------------- reach sets
def reach_box(t: int, params: GridWorldParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """Closed box of states reachable at exactly step t from the start box (per-axis bound max_step).

    With |a_i| <= max_step and zero actions allowed, the reachable set at step t is the start box
    grown by t * max_step on every side, and these sets are nested in t.
    """
    if t < 0:
        raise ValueError(f"step t must be >= 0, got {t}")
    grow = t * params.max_step
    return np.asarray(params.start_low) - grow, np.asarray(params.start_high) + grow


def reachable_at(states: np.ndarray, t: int, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """True where a state is reachable at step t by some policy (inside `reach_box(t)`; decided by the
    same arithmetic as `edge_of_reach`, so the two agree on box boundaries). states: [..., 2] -> [...] bool."""
    if t < 0:
        raise ValueError(f"step t must be >= 0, got {t}")
    return _outside_start_box(states, params) <= t * params.max_step


def _outside_start_box(states: np.ndarray, params: GridWorldParams) -> np.ndarray:
    """max_i(|s_i - c_i| - h_i) for the start box's centre c and half-widths h: negative inside it, and a
    state is reachable at step t iff this is <= t * max_step. Per coordinate (see `reward`)."""
    low, high = np.asarray(params.start_low), np.asarray(params.start_high)
    c, h = (low + high) / 2, (high - low) / 2
    ex = np.abs(states[..., 0] - c[0])
    ex -= h[0]
    ey = np.abs(states[..., 1] - c[1])
    ey -= h[1]
    return np.maximum(ex, ey, out=ex)


def edge_of_reach(states: np.ndarray, k: int, params: GridWorldParams = DEFAULT_PARAMS) -> np.ndarray:
    """Exact edge-of-reach test (Definition 1) for k-step rollouts from the start box.

    True exactly for states reachable at step k but at no step 0..k-1. Because the reach sets are
    nested boxes this is `in box(k) and not in box(k-1)`; for mu0 = U([-2,2]^2) and k = 10 it is
    11 < ||s||_inf <= 12. Departure: the paper's definition excludes only steps 1..k-1; we also
    exclude step 0 (the start support), which matters only for k = 1, where start states are
    inputs s_0 of the critic and so are not "never updated". states: [..., 2] -> [...] bool.
    """
    if k < 1:
        raise ValueError(f"rollout length k must be >= 1, got {k}")
    ex = _outside_start_box(states, params)  # reachable at step t iff ex <= t * max_step
    edge = ex > (k - 1) * params.max_step
    edge &= ex <= k * params.max_step
    return edge
