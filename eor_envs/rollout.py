"""Truncated-horizon rollouts: the one mechanism every eor dynamics plugs into.

Offline model-based RL collects k-step rollouts from a fixed set of start states (mu0 or the
states of a dataset) in some dynamics (the true grid world, the true MuJoCo simulator, a learned
ensemble). This module holds that loop once:

* :class:`BatchedDynamics` — the protocol a dynamics implements: pure batched `step` over
  explicit states, `observe` (state -> observation), action validation, and optionally exact
  edge-of-reach labels.
* start-state samplers — :class:`BoxStarts` (a uniform box such as mu0) and :class:`ArrayStarts`
  (uniform draws from a fixed array of states, e.g. a dataset's).
* :class:`TruncatedRolloutVectorEnv` — a Gymnasium `VectorEnv` running `num_envs` rollouts of
  length k in lockstep, autoreset disabled; :class:`SingleRolloutEnv` is the one-env shell.

Semantics of `TruncatedRolloutVectorEnv`:
  * `reset(seed=..., options=None)` draws `num_envs` start states from the sampler (seeded by
    `seed`); `options` may carry explicit start states in the dynamics' format (grid world:
    `{"states": [n, 2]}`; MuJoCo: `{"qpos": ..., "qvel": ...}`) and/or `"reset_mask"` ([n] bool,
    Gymnasium's convention for autoreset-disabled vector envs) to reset only some envs.
  * `step(actions)` advances every running env by one step. `info["rollout_step"]` is t, the
    number of steps taken so far in that env's rollout (1..k). After k steps every env is
    truncated. A terminated (or truncated) env stays done: further steps leave its observation
    unchanged, give reward 0 and repeat its done flags, until it is reset.
  * `info["edge_of_reach"]` flags next states that are edge-of-reach with respect to the env's
    own start sampler and k, where the dynamics can decide it exactly (grid world: a start box or a finite
    start set; the key is absent where they cannot, e.g. MuJoCo or a custom sampler).
  * Infos follow Gymnasium's vector convention: each key comes with a boolean `"_key"` mask of the
    envs it is valid for (the dynamics' own keys: the envs that stepped). `reset(seed=...)` takes one
    int: every env draws from one generator (a list of per-env seeds is refused).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space


@runtime_checkable
class BatchedDynamics(Protocol):
    """What a dynamics provides to the rollout env. All arrays are batched on axis 0."""

    single_observation_space: gym.spaces.Box
    single_action_space: gym.spaces.Box

    def validate_actions(self, actions: Any, num: int) -> np.ndarray:
        """Return actions as an [num, act_dim] array or raise ValueError naming the expected shape."""

    def states_from_options(self, options: dict, num: int) -> np.ndarray | None:
        """Explicit start states from `reset(options=...)`, or None when options carry none."""

    def observe(self, states: np.ndarray) -> np.ndarray:
        """Observations [n, obs_dim] of full states [n, state_dim]."""

    def step(self, states: np.ndarray, actions: np.ndarray, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(next_states [n, ds], rewards [n], terminated [n] bool, info of [n, ...] arrays)."""

    def edge_of_reach(self, next_states: np.ndarray, k: int, starts: StartStates) -> np.ndarray | None:
        """Exact edge-of-reach labels [n] bool of next states, or None where unknown."""


class StartStates(Protocol):
    """A start-state distribution: `sample(rng, num) -> states [num, state_dim]`."""

    def sample(self, rng: np.random.Generator, num: int) -> np.ndarray: ...


class BoxStarts:
    """Uniform start states in the box [low, high] (the grid world's mu0 = U([-2, 2]^2))."""

    def __init__(self, low, high):
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        if (self.low.ndim != 1 or self.low.shape != self.high.shape or np.any(self.low > self.high)
                or not np.isfinite(self.low).all() or not np.isfinite(self.high).all()):
            raise ValueError(f"invalid start box: low={self.low}, high={self.high} (finite 1-D corners, low <= high)")

    def sample(self, rng: np.random.Generator, num: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, size=(num, *self.low.shape))


class ArrayStarts:
    """Start states drawn uniformly, with replacement, from a fixed array (e.g. a dataset's states)."""

    def __init__(self, states):
        states = real_array(states, "start states", np.float64)  # the envs' float64 states (not complex, bool)
        if states.ndim != 2 or len(states) == 0:
            raise ValueError(f"start states must be a non-empty [n, state_dim] array, got {states.shape}")
        if not np.isfinite(states).all():
            raise ValueError("start states must be finite numbers")
        self.states = states

    def sample(self, rng: np.random.Generator, num: int) -> np.ndarray:
        return self.states[rng.integers(0, len(self.states), size=num)]


def check_seed(seed) -> None:
    """A native vector env draws all its envs from one generator, so it takes one int seed; Gymnasium's
    `sync` form also takes a list (one seed per env), which would silently mean something else here."""
    if isinstance(seed, list | tuple | np.ndarray):
        raise ValueError(f"a native vector env takes one int seed for all its envs, got {type(seed).__name__} "
                         f"{seed!r} (per-env seeds need vectorization_mode='sync')")


def real_array(value, name: str, dtype=None) -> np.ndarray:
    """`value` as an array of real numbers (int or float dtype; cast to `dtype` when given), else ValueError naming
    `name`: NumPy's casts would silently read bools as 0/1 and numeric strings as numbers, and drop the imaginary
    part of complex."""
    try:
        a = np.asarray(value)
    except ValueError as err:  # a ragged nested list
        raise ValueError(f"{name} must be a rectangular array of numbers: {err}") from None
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers, got dtype {a.dtype}")
    return a if dtype is None else a.astype(dtype, copy=False)


def check_count(value, name: str, minimum: int = 1, maximum: int | None = None) -> int:
    """An env argument that counts something (num_envs, rollout_length, num_threads, chunk_size): an int (not a
    bool, float or string, which int() would silently round or parse) in [minimum, maximum]; else ValueError."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {type(value).__name__} {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return int(value)


def check_number(value, name: str, low: float | None = None, high: float | None = None, open_low: bool = False,
                 open_high: bool = False) -> float:
    """A real-valued setting (a learning rate, a weight, a ratio): a finite int or float (not a bool or string) in
    the given bounds, closed unless `open_low`/`open_high`; else ValueError naming `name` and the bounds."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    ok = math.isfinite(value) and (low is None or (value > low if open_low else value >= low)) and (
        high is None or (value < high if open_high else value <= high))
    if not ok:
        lo = "" if low is None else f"{'>' if open_low else '>='} {low}"
        hi = "" if high is None else f"{'<' if open_high else '<='} {high}"
        bounds = " and ".join(filter(None, (lo, hi)))
        raise ValueError(f"{name} must be a finite number{' ' + bounds if bounds else ''}, got {value!r}")
    return float(value)


def reset_options(options) -> dict:
    """A copy of reset's `options` (None: none), refused unless a mapping, so a reset can check all of them
    before it seeds or draws anything: a reset that raises leaves the env as it was."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    return dict(options)


def check_reset_mask(mask, num_envs: int) -> np.ndarray:
    """Gymnasium's `reset_mask` option: a bool array [num_envs] (ints or NaN would be cast to a mask silently)."""
    m = np.asarray(mask)
    if m.dtype != np.bool_ or m.shape != (num_envs,):
        raise ValueError(f"reset_mask must be a bool array of shape [{num_envs}], got dtype {m.dtype} and shape "
                         f"{m.shape}")
    return m


def batch_of_one(value, shape: tuple, what: str = "action") -> np.ndarray:
    """A single env's action (or state) as a batch of one, its shape checked first, so the error names
    the shape the user must give, not the batched one."""
    value = np.asarray(value)
    if value.shape != tuple(shape):
        raise ValueError(f"{what} must have shape {tuple(shape)}, got {value.shape}")
    return value[None]


def refuse_render_mode(render_mode) -> None:
    """Rollout envs have no render modes; gym.make and gym.make_vec pass one only when the user gives it."""
    if render_mode is not None:
        raise ValueError(f"rollout envs do not render (render_modes []), got render_mode={render_mode!r}")


def require_finite(a: np.ndarray, name: str) -> None:
    """ValueError naming the first NaN or inf entry of `a` and its index (a batch [n, d]: env and component)."""
    if not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name} must be finite; got {a[bad]} at index {bad}")


def single_env_error(err: ValueError) -> ValueError:
    """A vector env's error about a batch of one, in the single env's terms: "shape [1, 6], got (1, 5)" becomes
    "shape [6], got (5,)" and "at index (0, 2)" becomes "at index 2", the shapes and indices the user gave."""
    msg = re.sub(r"shape \[1, ([^\]]+)\]", r"shape [\1]", str(err))
    msg = re.sub(r"got \(1, ([^)]*)\)", lambda m: f"got ({m.group(1)}{'' if ',' in m.group(1) else ','})", msg)
    msg = re.sub(r"at index \(0, (\d+)\)", r"at index \1", msg)
    return type(err)(msg)


def inner_np_random(attr: str) -> tuple[property, property]:
    """`np_random, np_random_seed` for a single-env shell over a vector env of one (`self.<attr>`): the generator
    the episodes draw from is the inner env's, so getting or setting the shell's must reach it, and its seed is
    the inner one's (-1 once a generator was set, Gymnasium's convention), not that of the shell's unused one."""
    def get(self) -> np.random.Generator:
        return getattr(self, attr).np_random

    def put(self, value: np.random.Generator) -> None:
        getattr(self, attr).np_random = value

    def seed(self) -> int:
        return getattr(self, attr).np_random_seed

    return (property(get, put, doc="The generator the episodes draw from: the inner vector env's."),
            property(seed, doc="The seed of that generator (-1 when it was set, not seeded)."))


def _check_starts(dynamics: BatchedDynamics, starts: StartStates) -> None:
    """Refuse a sampler whose states the dynamics cannot take (checked on one draw of a private RNG: the
    env's own stream is untouched), instead of failing obscurely at the first step."""
    if not callable(getattr(starts, "sample", None)):
        raise ValueError(f"starts must be a start-state sampler with sample(rng, n) (e.g. BoxStarts or "
                         f"ArrayStarts(states) for fixed states), got {type(starts).__name__}")
    probe = np.asarray(starts.sample(np.random.default_rng(0), 1))
    what = f"the start sampler's states (shape {probe.shape[1:]})"
    try:
        obs = np.asarray(dynamics.observe(probe))
    except (ValueError, IndexError, TypeError) as err:
        raise ValueError(f"{what} do not fit the dynamics: {err}") from None
    want = dynamics.single_observation_space.shape
    if obs.shape[1:] != want:
        raise ValueError(f"{what} give observations of shape {obs.shape[1:]}; the observation space has {want}")


class TruncatedRolloutVectorEnv(VectorEnv):
    """`num_envs` k-step rollouts in lockstep over a :class:`BatchedDynamics` (autoreset disabled)."""

    metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}

    def __init__(self, dynamics: BatchedDynamics, starts: StartStates, num_envs: int = 1, rollout_length: int = 10):
        num_envs, rollout_length = check_count(num_envs, "num_envs"), check_count(rollout_length, "rollout_length")
        _check_starts(dynamics, starts)
        self.dynamics = dynamics
        self.starts = starts
        self.num_envs = num_envs
        self.rollout_length = rollout_length
        self.single_observation_space = dynamics.single_observation_space
        self.single_action_space = dynamics.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._states: np.ndarray | None = None
        self._obs: np.ndarray | None = None
        self._t = np.zeros(self.num_envs, dtype=np.int64)
        self._terminated = np.zeros(self.num_envs, dtype=bool)
        self._truncated = np.zeros(self.num_envs, dtype=bool)
        self._info_fields: dict = {}  # key -> (per-env shape, dtype) of the dynamics' info

    @property
    def states(self) -> np.ndarray:
        """The current full states [num_envs, state_dim] (read-only view)."""
        if self._states is None:
            raise gym.error.ResetNeeded("call reset() before reading states")
        view = self._states.view()
        view.flags.writeable = False
        return view

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_seed(seed)
        options = reset_options(options)  # every option is checked before the generator is seeded or drawn from
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = check_reset_mask(mask, self.num_envs)
        given = self.dynamics.states_from_options(options, self.num_envs) if options else None
        if options and given is None:
            raise ValueError(f"unknown reset options {sorted(options)}")
        super().reset(seed=seed)  # seeds self.np_random (Gymnasium's seeding)
        new = given if given is not None else self.starts.sample(self.np_random, self.num_envs)
        if mask is None or self._states is None:
            self._states = np.array(new, copy=True)
            self._t[:] = 0
            self._terminated[:] = False
            self._truncated[:] = False
        else:
            states = self._states.copy()
            states[mask] = new[mask]
            self._states = states
            self._t[mask] = 0
            self._terminated[mask] = False
            self._truncated[mask] = False
        self._obs = self._observe(self._states)
        return self._obs, {"rollout_step": self._t.copy(), "_rollout_step": np.ones(self.num_envs, dtype=bool)}

    def _observe(self, states: np.ndarray) -> np.ndarray:
        """Observations that share no memory with the states (grid world: obs = state), so a caller that
        edits its observations in place cannot move the envs."""
        obs = np.asarray(self.dynamics.observe(states), dtype=self.single_observation_space.dtype)
        return obs.copy() if np.may_share_memory(obs, states) else obs

    def step(self, actions):
        if self._states is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = self.dynamics.validate_actions(actions, self.num_envs)
        done = self._terminated | self._truncated
        stepped = ~done
        if not done.any():  # the common case: one batched call, no masking copies
            nxt, rew, term, info = self.dynamics.step(self._states, actions, self.np_random)
            self._info_fields = _fields(info)
            self._t += 1
        else:
            run = ~done
            nxt, rew, term = self._states.copy(), np.zeros(self.num_envs), self._terminated.copy()
            if run.any():
                n_r, r_r, t_r, i_r = self.dynamics.step(self._states[run], actions[run], self.np_random)
                nxt[run], rew[run], term[run] = n_r, r_r, t_r
                self._info_fields = _fields(i_r)
            else:
                i_r = {}
            # Done envs get zeros; the keys stay the same even when every env is done.
            info = {k: np.zeros((self.num_envs, *shape), dtype=dtype)
                    for k, (shape, dtype) in self._info_fields.items()}
            for key, val in i_r.items():
                info[key][run] = val
            self._t[run] += 1
        info.update({f"_{key}": stepped.copy() for key in list(info)})  # Gymnasium's per-key env masks
        self._states = nxt
        self._terminated = np.asarray(term, dtype=bool)
        self._truncated = (self._t >= self.rollout_length) & ~self._terminated
        every = np.ones(self.num_envs, dtype=bool)
        info["rollout_step"], info["_rollout_step"] = self._t.copy(), every
        edge = self.dynamics.edge_of_reach(nxt, self.rollout_length, self.starts)
        if edge is not None:  # an env done before this step made no transition: False, and valid
            info["edge_of_reach"], info["_edge_of_reach"] = edge & ~done, every.copy()
        self._obs = self._observe(nxt)
        return self._obs, rew, self._terminated.copy(), self._truncated.copy(), info


class SingleRolloutEnv(gym.Env):
    """The single-env form of a rollout env: a :class:`TruncatedRolloutVectorEnv` of one."""

    metadata = {"render_modes": []}

    def __init__(self, vector_env: TruncatedRolloutVectorEnv, render_mode: str | None = None):
        if vector_env.num_envs != 1:
            raise ValueError("SingleRolloutEnv wraps a vector env with num_envs == 1")
        refuse_render_mode(render_mode)
        self.vector_env = vector_env
        self.observation_space = vector_env.single_observation_space
        self.action_space = vector_env.single_action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        opts = None
        if options := reset_options(options):  # single-env options hold one state; the vector env wants a batch
            opts = {k: np.asarray(v)[None] if k != "reset_mask" else v for k, v in options.items()}
        try:
            obs, info = self.vector_env.reset(seed=seed, options=opts)
        except ValueError as err:  # checked as a batch of one: say it in the single env's shapes
            raise single_env_error(err) from None
        return obs[0], _unbatch(info)

    def step(self, action):
        batch = batch_of_one(action, self.action_space.shape)  # (its error is in the single env's terms already)
        try:
            obs, rew, term, trunc, info = self.vector_env.step(batch)
        except ValueError as err:
            raise single_env_error(err) from None
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), _unbatch(info)

    np_random, np_random_seed = inner_np_random("vector_env")

    def close(self):
        self.vector_env.close()  # e.g. the MuJoCo oracle's thread pool
        super().close()


def _fields(info: dict) -> dict:
    """key -> (per-env shape, dtype) of a batched info dict (to fill done envs with zeros)."""
    return {k: (np.shape(v)[1:], np.asarray(v).dtype) for k, v in info.items()}


def _unbatch(info: dict) -> dict:
    """A single env's info from a batch of one (without the vector form's `_key` masks)."""
    return {k: (v[0].item() if np.ndim(v[0]) == 0 else v[0]) for k, v in info.items() if not k.startswith("_")}
