"""Gymnasium shells over the grid-world core: the evaluation env (single and native vector)
and the k-step truncated-rollout env. See :mod:`eor_envs.gridworld.core` for the semantics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..rollout import (
    ArrayStarts,
    BoxStarts,
    SingleRolloutEnv,
    StartStates,
    TruncatedRolloutVectorEnv,
    batch_of_one,
    check_count,
    check_seed,
    inner_np_random,
    refuse_render_mode,
    reset_options,
    single_env_error,
)
from . import core
from .core import DEFAULT_PARAMS, GridWorldParams
from .point_reach import PointReach


def _spaces(params: GridWorldParams):
    obs = gym.spaces.Box(-np.inf, np.inf, shape=(core.STATE_DIM,), dtype=np.float64)
    act = gym.spaces.Box(-params.max_step, params.max_step, shape=(core.ACTION_DIM,), dtype=np.float32)
    return obs, act


def _params(goal=None, horizon=None, gamma=None) -> GridWorldParams:
    kw = {k: v for k, v in (("goal", goal), ("horizon", horizon), ("gamma", gamma)) if v is not None}
    if "goal" in kw:
        g = kw["goal"]
        try:
            goal = np.asarray(g, dtype=np.float64) if not isinstance(g, str) else None
        except (TypeError, ValueError):
            goal = None
        if goal is None or goal.shape != (2,) or not np.isfinite(goal).all():  # (None, 1) casts to NaN
            raise ValueError(f"goal must be a pair of numbers (x, y), got {g!r}")
        kw["goal"] = (float(goal[0]), float(goal[1]))
    return GridWorldParams(**kw) if kw else DEFAULT_PARAMS


def _render_mode(mode, metadata) -> str | None:
    if mode is not None and mode not in metadata["render_modes"]:
        raise ValueError(f"render_mode must be None or one of {metadata['render_modes']}, got {mode!r}")
    return mode


class GridWorldDynamics:
    """The true grid-world dynamics as a :class:`~eor_envs.rollout.BatchedDynamics` (state = obs)."""

    def __init__(self, params: GridWorldParams = DEFAULT_PARAMS):
        self.params = params
        self.single_observation_space, self.single_action_space = _spaces(params)
        self._reach_of, self._reach = None, None  # the ArrayStarts sampler whose PointReach is kept, and it

    def validate_actions(self, actions, num):
        return core.validate_actions(actions, num)

    def states_from_options(self, options, num):
        if "states" not in options:
            return None
        if extra := sorted(set(options) - {"states"}):  # a typo beside the states is not ignored
            raise ValueError(f"unknown reset options {extra}")
        return core.validate_states(options["states"], num)

    def observe(self, states):
        return states

    def step(self, states, actions, rng):
        rew = core.reward(states, self.params)  # reward at the state the action is taken in
        return core.step(states, actions, self.params), rew, np.zeros(len(states), dtype=bool), {}

    def edge_of_reach(self, next_states, k, starts):
        if isinstance(starts, ArrayStarts):  # a finite start set (e.g. a dataset's states): the union of its boxes
            if self._reach_of is not starts:  # built once per sampler (it sorts the sampler's states)
                self._reach_of, self._reach = starts, PointReach(starts.states, self.params.max_step)
            return self._reach.edge_of_reach(next_states, k)
        if not isinstance(starts, BoxStarts):
            return None
        params = GridWorldParams(goal=self.params.goal, start_low=tuple(starts.low), start_high=tuple(starts.high),
                                 max_step=self.params.max_step)
        return core.edge_of_reach(next_states, k, params)


class GridWorldVectorEnv(VectorEnv):
    """## Description
    `num_envs` copies of the continuous 2D grid world of the RAVL paper (section 5), stepped as one
    batched NumPy call. This is the evaluation environment (`eor/GridWorld-v0`) in native vector form.

    ## Action Space
    `Box(-1, 1, (2,), float32)`: a displacement (dx, dy). Values outside [-1, 1] are clipped per axis;
    NaN/inf or a wrong shape raise ValueError.

    ## Observation Space
    `Box(-inf, inf, (2,), float64)`: the position (x, y); the plane is unbounded.

    ## Rewards
    R(s, a) = exp(-0.5 ||s - g||^2), g = (4, 8), at the state s in which the action is taken; in (0, 1].

    ## Starting State
    Uniform on [-2, 2]^2 (mu0), seeded by `reset(seed=...)` with one int; one generator for all envs (a `sync`
    vector env of single envs seeds env i with seed + i: the two modes draw different starts).

    ## Episode End
    Never terminates; truncated after H = 30 steps by the env itself (the spec's `max_episode_steps` is
    None, so `gym.make` adds no TimeLimit: the horizon is an argument). Vector autoreset: Gymnasium's NEXT_STEP mode.

    ## Arguments
    `num_envs`, `goal` (default (4, 8)), `horizon` (default 30), `render_mode` (`"rgb_array"`: one frame per env).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, num_envs: int = 1, goal=None, horizon=None, render_mode: str | None = None):
        self.num_envs = check_count(num_envs, "num_envs")
        self.params = _params(goal, horizon)
        self.single_observation_space, self.single_action_space = _spaces(self.params)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = _render_mode(render_mode, self.metadata)
        self._states = None
        self._t = np.zeros(self.num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        check_seed(seed)
        options = reset_options(options)  # all checked before seeding: a reset that raises leaves the env as it was
        given = core.validate_states(options.pop("states"), self.num_envs).copy() if "states" in options else None
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        super().reset(seed=seed)
        self._states = given if given is not None else core.sample_starts(self.np_random, self.num_envs, self.params)
        self._t[:] = 0
        self._needs_reset[:] = False
        return self._states.copy(), {}  # a copy: a caller editing its observations must not move the envs

    def step(self, actions):
        if self._states is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = core.validate_actions(actions, self.num_envs)
        rew = core.reward(self._states, self.params)
        nxt = core.step(self._states, a, self.params)
        self._t += 1
        if self._needs_reset.any():  # NEXT_STEP autoreset: these envs start anew, reward 0
            m = self._needs_reset
            nxt[m] = core.sample_starts(self.np_random, int(m.sum()), self.params)
            rew[m] = 0.0
            self._t[m] = 0
        self._states = nxt
        truncated = self._t >= self.params.horizon
        self._needs_reset = truncated.copy()
        return nxt.copy(), rew, np.zeros(self.num_envs, dtype=bool), truncated, {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_rgb
        if self._states is None:  # before the first reset: the map alone, once per env
            return (render_rgb(self.params, None),) * self.num_envs
        return tuple(render_rgb(self.params, self._states[i:i + 1]) for i in range(self.num_envs))


class GridWorldEnv(gym.Env):
    __doc__ = GridWorldVectorEnv.__doc__.replace("`num_envs` copies of the", "The").replace(
        ", stepped as one\n    batched NumPy call", "").replace(" in native vector form", "").replace(
        " Vector autoreset: Gymnasium's NEXT_STEP mode.",
        " A step after the end raises `ResetNeeded`: call `reset()`.").replace(
        "; one generator for all envs (a `sync`\n    vector env of single envs seeds env i with seed + i: the "
        "two modes draw different starts)", "").replace("`num_envs`, ", "").replace(": one frame per env", "")

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, goal=None, horizon=None, render_mode: str | None = None):
        self._vec = GridWorldVectorEnv(1, goal=goal, horizon=horizon, render_mode=render_mode)
        self.params = self._vec.params
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.render_mode = render_mode
        self._ended = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options and "states" in options:
            options = {**options, "states": batch_of_one(options["states"], (core.STATE_DIM,), 'options["states"]')}
        try:
            obs, info = self._vec.reset(seed=seed, options=options)
        except ValueError as err:  # checked as a batch of one: say it in the single env's shapes
            raise single_env_error(err) from None
        self._ended = False
        return obs[0], info

    def step(self, action):
        # A single env does not autoreset (the vector core's NEXT_STEP mode would start a new episode here).
        if self._ended:
            raise gym.error.ResetNeeded(f"the episode was truncated at step {self.params.horizon}: call reset()")
        batch = batch_of_one(action, self.action_space.shape)  # (its error is in the single env's terms already)
        try:
            obs, rew, term, trunc, info = self._vec.step(batch)
        except ValueError as err:  # checked as a batch of one: say it in the single env's shapes
            raise single_env_error(err) from None
        self._ended = bool(term[0] or trunc[0])
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), info

    np_random, np_random_seed = inner_np_random("_vec")  # the generator the episodes draw from: the core's

    def render(self):
        frames = self._vec.render()
        return None if frames is None else frames[0]


# ----------------------------------------------------------------------------- rollout env
def make_rollout_vector_env(num_envs: int = 1, rollout_length: int = 10, goal=None,
                            starts: StartStates | None = None, render_mode: str | None = None
                            ) -> TruncatedRolloutVectorEnv:
    """Vector entry point of `eor/GridWorldRollout-v0`: k-step truncated rollouts from mu0.

    ## Description
    The data-collection side of the paper's section 5: `num_envs` rollouts of `rollout_length` (k)
    steps in the true grid-world dynamics, all started from mu0 (or from `reset(options={"states": ...})`).
    ## Action Space / Observation Space / Rewards
    As `eor/GridWorld-v0`.
    ## Starting State
    mu0 = U([-2, 2]^2), or `starts` (any sampler), or explicit states in `reset(options={"states": [n, 2]})`.
    ## Episode End
    Truncated after k steps; autoreset disabled (reset, or reset with `options={"reset_mask": m}`).
    `info["rollout_step"]` is t and `info["edge_of_reach"]` flags next states reachable at step k and at
    no earlier step (exact; relative to the start box of the sampler, 11 < ||s||_inf <= 12 for k = 10, or to
    an `ArrayStarts` set: sup-norm distance to the nearest start in (k - 1, k]; absent for other samplers).
    ## Arguments
    `num_envs`, `rollout_length` (k >= 1, default 10), `goal`, `starts` (a BoxStarts/ArrayStarts sampler).
    """
    refuse_render_mode(render_mode)
    params = _params(goal)
    starts = starts if starts is not None else BoxStarts(params.start_low, params.start_high)
    return TruncatedRolloutVectorEnv(GridWorldDynamics(params), starts, num_envs, rollout_length)


def make_rollout_env(rollout_length: int = 10, goal=None, starts: StartStates | None = None,
                     render_mode: str | None = None) -> SingleRolloutEnv:
    """Entry point of `eor/GridWorldRollout-v0` for `gym.make`: the vector env of one."""
    return SingleRolloutEnv(make_rollout_vector_env(1, rollout_length, goal, starts), render_mode)


make_rollout_env.__doc__ += "\n" + make_rollout_vector_env.__doc__
