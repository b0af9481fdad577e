"""Task specs of the MuJoCo oracle suite: Hopper-v5, HalfCheetah-v5, Walker2d-v5 as batched functions.

A :class:`TaskSpec` holds, for one Gymnasium v5 task with its default kwargs, everything that is not
the simulator itself: the observation layout, the map full state (qpos, qvel) <-> observation, the
frame skip and timestep, the v5 reward terms and the v5 termination conditions. Every function is
batched over axis 0 and written with the same floating-point operations, in the same order, as
`gymnasium/envs/mujoco/{hopper,walker2d,half_cheetah}_v5.py`, so results agree bit for bit.

Full state: `qpos` [n, nq] *including* the root x position qpos[:, 0], and `qvel` [n, nv].
Observation (v5 default `exclude_current_positions_from_observation=True`):
`concat(qpos[:, 1:], qvel)`, with qvel clipped to [-10, 10] for Hopper and Walker2d (not HalfCheetah).

This module imports neither mujoco nor torch: learned models use `observe` and `termination_from_obs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rollout import real_array

_INF = float("inf")


@dataclass(frozen=True)
class TaskSpec:
    """One v5 locomotion task. Fields hold Gymnasium's default kwargs for that task."""

    name: str  # "hopper" | "halfcheetah" | "walker2d"
    gym_id: str  # "Hopper-v5" ...
    xml_file: str  # the Gymnasium asset the oracle loads
    nq: int
    nv: int
    act_dim: int
    frame_skip: int
    timestep: float  # model.opt.timestep of the xml
    forward_reward_weight: float = 1.0
    ctrl_cost_weight: float = 1e-3
    healthy_reward: float = 1.0  # 0 for HalfCheetah (no healthy term)
    terminate_when_unhealthy: bool = True  # False for HalfCheetah (never terminates)
    healthy_z_range: tuple[float, float] | None = None  # bounds on qpos[1] (strict)
    healthy_angle_range: tuple[float, float] | None = None  # bounds on qpos[2] (strict)
    healthy_state_range: tuple[float, float] | None = None  # Hopper: bounds on concat(qpos, qvel)[2:]
    obs_velocity_clip: float | None = None  # Hopper/Walker2d clip qvel to [-10, 10] in the observation

    # ------------------------------------------------------------------ layout
    @property
    def obs_dim(self) -> int:
        return self.nq - 1 + self.nv

    @property
    def state_dim(self) -> int:
        """Size of the oracle's full state concat(qpos, qvel)."""
        return self.nq + self.nv

    @property
    def dt(self) -> float:
        """Time between actions; computed as Gymnasium's `MujocoEnv.dt` (timestep * frame_skip)."""
        return self.timestep * self.frame_skip

    @property
    def has_healthy_term(self) -> bool:
        """Whether v5 has a healthy reward / health check (Hopper, Walker2d; not HalfCheetah)."""
        return any(r is not None for r in (self.healthy_z_range, self.healthy_angle_range, self.healthy_state_range))

    # ------------------------------------------------------------------ state <-> obs
    def observe(self, qpos, qvel) -> np.ndarray:
        """Observations [n, obs_dim] of full states (v5 `_get_obs`)."""
        qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
        if self.obs_velocity_clip is not None:
            qvel = np.clip(qvel, -self.obs_velocity_clip, self.obs_velocity_clip)
        return np.concatenate((qpos[..., 1:], qvel), axis=-1)

    def check_state(self, qpos, qvel, num: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) as float64 after checking them: finite, qpos [num, nq] (root x included), qvel [num, nv]
        (one batch size); else ValueError naming the array. The oracle's and the model env's reset options."""
        qpos = real_array(qpos, "qpos", np.float64)
        qvel = real_array(qvel, "qvel", np.float64)
        n = "n" if num is None else num
        if qpos.ndim != 2 or qpos.shape[1] != self.nq or (num is not None and len(qpos) != num):
            raise ValueError(f"{self.gym_id} qpos must have shape [{n}, {self.nq}] (root x included), got {qpos.shape}")
        if qvel.ndim != 2 or qvel.shape[1] != self.nv or len(qvel) != len(qpos):
            raise ValueError(f"{self.gym_id} qvel must have shape [{len(qpos)}, {self.nv}], got {qvel.shape}")
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError("qpos and qvel must be finite")
        return qpos, qvel

    def observe_checked(self, qpos, qvel, num: int | None = None) -> np.ndarray:
        """`observe` of states that `check_state` accepts (a model env's qpos/qvel reset options)."""
        return self.observe(*self.check_state(qpos, qvel, num))

    def state_from_obs(self, obs, x_position=0.0) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of observations, with the root x (not in the observation) set to `x_position`.

        Exact inverse of `observe` except for (a) the root x, which no v5 reward or termination
        depends on except through its change, and (b) Hopper/Walker2d velocities beyond +-10,
        which the observation clips (the true velocity is lost).
        """
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"{self.gym_id} observations must have last dimension {self.obs_dim}, got {obs.shape}")
        x = np.broadcast_to(np.asarray(x_position, dtype=np.float64), obs.shape[:-1])[..., None]
        qpos = np.concatenate((x, obs[..., : self.nq - 1]), axis=-1)
        return qpos, obs[..., self.nq - 1:].copy()

    def split_state(self, states) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) views of oracle states concat(qpos, qvel) [n, nq + nv]."""
        return states[..., : self.nq], states[..., self.nq:]

    # ------------------------------------------------------------------ termination
    def _healthy(self, z, angle, state_tail) -> np.ndarray:
        """v5 `is_healthy` from z = qpos[1], angle = qpos[2] and (Hopper) concat(qpos, qvel)[2:].

        Strict inequalities as in v5; NaN compares False and is therefore unhealthy.
        """
        healthy = np.ones(np.shape(z), dtype=bool)
        if self.healthy_state_range is not None:
            lo, hi = self.healthy_state_range
            healthy &= np.all(np.logical_and(lo < state_tail, state_tail < hi), axis=-1)
        if self.healthy_z_range is not None:
            lo, hi = self.healthy_z_range
            healthy &= (lo < z) & (z < hi)
        if self.healthy_angle_range is not None:
            lo, hi = self.healthy_angle_range
            healthy &= (lo < angle) & (angle < hi)
        return healthy

    def is_healthy(self, qpos, qvel) -> np.ndarray:
        """v5 `is_healthy` [n] bool of full states (always True for HalfCheetah)."""
        qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
        tail = np.concatenate((qpos[..., 2:], qvel), axis=-1)  # v5: self.state_vector()[2:]
        return self._healthy(qpos[..., 1], qpos[..., 2], tail)

    def termination_from_state(self, qpos, qvel) -> np.ndarray:
        """Exact v5 `terminated` [n] bool of next full states: `not is_healthy and terminate_when_unhealthy`."""
        healthy = self.is_healthy(qpos, qvel)
        if not self.terminate_when_unhealthy:
            return np.zeros(healthy.shape, dtype=bool)
        return ~healthy

    def termination_from_obs(self, obs) -> np.ndarray:
        """MOPO-style `terminated` [n] bool of next observations (for learned models).

        The v5 condition evaluated on the observation (z = obs[0], angle = obs[1], Hopper's state
        range on obs[1:]), plus: any non-finite observation terminates (for every task). It equals
        `termination_from_state` on observations of finite states, except Hopper states with some
        |qvel| >= 100, whose velocity the observation clips to 10 (v5 terminates, this cannot see it).
        Unlike OfflineRL-Kit's hopper function it tests `abs(obs[1:]) < 100`, not `abs(obs[1:] < 100)`.
        """
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"{self.gym_id} observations must have last dimension {self.obs_dim}, got {obs.shape}")
        finite = np.isfinite(obs).all(axis=-1)
        if not self.terminate_when_unhealthy:
            return ~finite
        # obs[1:] is concat(qpos[2:], clipped qvel) = the observed part of state_vector()[2:]
        return ~(self._healthy(obs[..., 0], obs[..., 1], obs[..., 1:]) & finite)

    # ------------------------------------------------------------------ reward
    def control_cost(self, actions) -> np.ndarray:
        """v5 `control_cost` [n]: ctrl_cost_weight * sum(action^2), in the actions' own float dtype.

        v5 computes it from the action as passed (float32 for `action_space` samples): a Python
        float times a float32 array stays float32 under NumPy's promotion rules, and so does this.
        """
        actions = np.asarray(actions)
        if not np.issubdtype(actions.dtype, np.floating):
            actions = actions.astype(np.float64)
        return self.ctrl_cost_weight * np.sum(np.square(actions), axis=-1)

    def reward_terms(self, x_before, qpos_after, qvel_after, actions) -> dict[str, np.ndarray]:
        """The v5 reward and its terms [n] for one step from root x `x_before` to (qpos_after, qvel_after).

        Keys as v5's info: reward, x_velocity, reward_forward, reward_ctrl, and reward_survive
        (Hopper/Walker2d). The survive term uses the *next* state's health, as v5 does.
        """
        x_velocity = (np.asarray(qpos_after)[..., 0] - np.asarray(x_before)) / self.dt
        forward = self.forward_reward_weight * x_velocity
        ctrl = self.control_cost(actions)
        out = {"x_velocity": x_velocity, "reward_forward": forward, "reward_ctrl": -ctrl}
        if self.has_healthy_term:
            survive = self.is_healthy(qpos_after, qvel_after) * self.healthy_reward
            out["reward_survive"] = survive
            out["reward"] = (forward + survive) - ctrl
        else:
            out["reward"] = forward - ctrl
        return out

    def reward(self, x_before, qpos_after, qvel_after, actions) -> np.ndarray:
        """The v5 reward [n] (see :meth:`reward_terms`)."""
        return self.reward_terms(x_before, qpos_after, qvel_after, actions)["reward"]


HOPPER = TaskSpec(
    name="hopper", gym_id="Hopper-v5", xml_file="hopper.xml", nq=6, nv=6, act_dim=3, frame_skip=4,
    timestep=0.002, ctrl_cost_weight=1e-3, healthy_reward=1.0, terminate_when_unhealthy=True,
    healthy_z_range=(0.7, _INF), healthy_angle_range=(-0.2, 0.2), healthy_state_range=(-100.0, 100.0),
    obs_velocity_clip=10.0,
)
WALKER2D = TaskSpec(
    name="walker2d", gym_id="Walker2d-v5", xml_file="walker2d_v5.xml", nq=9, nv=9, act_dim=6, frame_skip=4,
    timestep=0.002, ctrl_cost_weight=1e-3, healthy_reward=1.0, terminate_when_unhealthy=True,
    healthy_z_range=(0.8, 2.0), healthy_angle_range=(-1.0, 1.0), obs_velocity_clip=10.0,
)
HALFCHEETAH = TaskSpec(
    name="halfcheetah", gym_id="HalfCheetah-v5", xml_file="half_cheetah.xml", nq=9, nv=9, act_dim=6,
    frame_skip=5, timestep=0.01, ctrl_cost_weight=0.1, healthy_reward=0.0, terminate_when_unhealthy=False,
)

TASKS: dict[str, TaskSpec] = {t.name: t for t in (HOPPER, HALFCHEETAH, WALKER2D)}
_ALIASES = {t.gym_id.lower(): t.name for t in TASKS.values()} | {"half_cheetah": "halfcheetah"}


def get_task(name: str | TaskSpec) -> TaskSpec:
    """The spec of "hopper" / "halfcheetah" / "walker2d" or of a Gymnasium id ("Hopper-v5", ...)."""
    if isinstance(name, TaskSpec):
        return name
    key = str(name).lower()
    key = _ALIASES.get(key, key)
    if key not in TASKS:
        raise ValueError(f"unknown MuJoCo task {name!r}; expected one of {sorted(TASKS)} or "
                         f"{sorted(t.gym_id for t in TASKS.values())}")
    return TASKS[key]


def task_from_dataset_id(dataset_id: str) -> TaskSpec:
    """The task of an eor dataset id such as "eor/hopper/medium-v0" (its second path component)."""
    parts = str(dataset_id).split("/")
    if len(parts) < 3 or parts[1].lower() not in TASKS:
        raise ValueError(f"cannot tell the MuJoCo task of dataset id {dataset_id!r}; expected "
                         f"'eor/<task>/<name>-v0' with task in {sorted(TASKS)}")
    return TASKS[parts[1].lower()]
