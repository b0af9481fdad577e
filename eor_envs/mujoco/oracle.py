"""The true MuJoCo dynamics ("Oracle" of the paper's table 1) as batched truncated-horizon rollouts.

:class:`MujocoOracleDynamics` implements :class:`eor_envs.rollout.BatchedDynamics` with
`mujoco.rollout`: one MjData per thread of a persistent thread pool, each action held for
`frame_skip` physics steps, rewards and terminations as Gymnasium v5 computes them
(:mod:`eor_envs.mujoco.tasks`). The oracle state is concat(qpos, qvel), root x included.

Warm start. MuJoCo's constraint solver starts from `qacc_warmstart`; Gymnasium's MjData keeps it
between steps, and `set_state` does not touch it, so Gymnasium's next step depends on the history
of that MjData. The oracle state is (qpos, qvel) only, so every oracle step starts from a zero warm
start: the state of an MjData right after `mj_resetData`, i.e. of a Gymnasium env just reset. One
oracle step is then bit-identical to `env.reset(); env.unwrapped.set_state(qpos, qvel); env.step(a)`.
Against a Gymnasium env that has stepped before (stale warm start), or over k consecutive
Gymnasium steps, results differ only at the solver's tolerance (measured <= 2e-10 over 5 steps on synthetic
states; on a real dataset's transitions 3 of 100,061 differ by more than 1e-12, at most 1.2e-7: docs/mujoco.md).

Divergence. On NaN/inf/huge qpos, qvel or qacc MuJoCo prints a warning and silently *resets* the
simulation to qpos0 (Gymnasium then returns a healthy-looking state). The oracle starts each step at
time 1.0 (time enters none of these models); a reset sets time to 0, so a final time below 1.0
reveals it per rollout. Such rows, and any non-finite result, get `info["diverged"] = True`,
terminated = True, reward 0, and keep their pre-step state (never the reset garbage).
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from ..rollout import (
    ArrayStarts,
    SingleRolloutEnv,
    StartStates,
    TruncatedRolloutVectorEnv,
    check_count,
    real_array,
    refuse_render_mode,
    require_finite,
)
from .starts import V5ResetStarts, dataset_start_states
from .tasks import TaskSpec, get_task, task_from_dataset_id

_FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_START_TIME = 1.0  # > frame_skip * timestep, so a MuJoCo reset mid-step shows as time < 1 (see above)


def default_num_threads() -> int:
    """Threads = the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def load_model(task: TaskSpec | str) -> mujoco.MjModel:
    """The task's MjModel, compiled from Gymnasium's own asset exactly as `MujocoEnv` does."""
    spec = get_task(task)
    import gymnasium.envs.mujoco as gym_mujoco  # where Gymnasium keeps its xml assets

    path = Path(gym_mujoco.__file__).parent / "assets" / spec.xml_file
    return mujoco.MjModel.from_xml_path(str(path))


class MujocoOracleDynamics:
    """Batched true dynamics of a v5 task. States: concat(qpos, qvel) [n, nq + nv] float64."""

    def __init__(self, task: TaskSpec | str, num_threads: int | None = None):
        self.task = get_task(task)
        # one MjData per thread: a typo of 10**6 would exhaust memory, so at most 4 per core this process may use
        self.num_threads = (default_num_threads() if num_threads is None
                            else check_count(num_threads, "num_threads", 1, 4 * default_num_threads()))
        self._build()

    def _build(self) -> None:
        t = self.task
        self.model = load_model(t)
        m = self.model
        if (m.nq, m.nv, m.nu, m.na, m.opt.timestep) != (t.nq, t.nv, t.act_dim, 0, t.timestep):
            raise RuntimeError(f"{t.xml_file} does not match the {t.gym_id} spec (nq, nv, nu, na, timestep)")
        # One MjData per thread; with one thread the pool runs on the calling thread (nthread=0).
        self._datas = [mujoco.MjData(m) for _ in range(self.num_threads)]
        self._pool = mj_rollout.Rollout(nthread=self.num_threads if self.num_threads > 1 else 0)
        self._nstate = mujoco.mj_stateSize(m, _FULLPHYSICS)
        self._qpos_at = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME.value)  # spec order: time, qpos, qvel..
        self._qvel_at = self._qpos_at + t.nq
        template = np.empty(self._nstate)
        mujoco.mj_getState(m, self._datas[0], template, _FULLPHYSICS)  # a freshly reset MjData
        self._template = template
        self._models: list[mujoco.MjModel] = []  # [model] * nbatch, cached for the call
        self.init_qpos = m.qpos0.copy()
        low, high = m.actuator_ctrlrange.T.astype(np.float32)  # Gymnasium's action space
        self.single_action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(t.obs_dim,), dtype=np.float64)

    # pickling: MjData and the thread pool are rebuilt, not copied
    def __getstate__(self):
        return {"task": self.task, "num_threads": self.num_threads}

    def __setstate__(self, state):
        self.task, self.num_threads = state["task"], state["num_threads"]
        self._build()

    def close(self) -> None:
        if getattr(self, "_pool", None) is not None:
            self._pool.close()
            self._pool = None

    # ------------------------------------------------------------------ BatchedDynamics
    def validate_actions(self, actions, num: int) -> np.ndarray:
        """[num, act_dim] actions, finite. float32 input stays float32 (v5 computes the control cost in
        the action's dtype); anything else becomes float64. Out-of-range actions are not clipped
        here: MuJoCo clamps the control to ctrlrange, the control cost uses the action as given (v5)."""
        a = real_array(actions, "actions")
        if a.dtype != np.float32:
            a = a.astype(np.float64)
        if a.ndim != 2 or a.shape != (num, self.task.act_dim):
            raise ValueError(f"{self.task.gym_id} actions must have shape [{num}, {self.task.act_dim}], got {a.shape}")
        require_finite(a, "actions")
        with np.errstate(over="ignore"):
            cost_finite = np.isfinite(np.square(a).sum(axis=1))
        if not cost_finite.all():  # v5's arithmetic would give the reward -inf, and no flag would say so
            row = int(np.flatnonzero(~cost_finite)[0])
            raise ValueError(f"actions too large: the control cost sum(a^2) of row {row} overflows {a.dtype} "
                             f"(largest |a| {np.abs(a[row]).max():g}); the action space is [-1, 1]")
        return a

    def validate_states(self, qpos, qvel, num: int | None = None) -> np.ndarray:
        """concat(qpos, qvel) [num, nq + nv] of finite qpos [num, nq] and qvel [num, nv]; else ValueError."""
        return np.concatenate(self.task.check_state(qpos, qvel, num), axis=1)

    def states_from_options(self, options: dict, num: int) -> np.ndarray | None:
        if "qpos" not in options and "qvel" not in options:
            return None
        if "qpos" not in options or "qvel" not in options:
            raise ValueError("reset options must give both 'qpos' [n, nq] and 'qvel' [n, nv]")
        extra = set(options) - {"qpos", "qvel"}
        if extra:
            raise ValueError(f"unknown reset options {sorted(extra)}")
        return self.validate_states(options["qpos"], options["qvel"], num)

    def observe(self, states: np.ndarray) -> np.ndarray:
        return self.task.observe(*self.task.split_state(states))

    def simulate(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Next states [n, nq + nv] after holding each action for frame_skip physics steps, and a
        [n] bool flag of rows that diverged (their next state is meaningless)."""
        t, n = self.task, len(states)
        if self._pool is None:
            raise gym.error.ClosedEnvironmentError("the oracle dynamics were closed")
        # mujoco.rollout runs with skip_checks=True: a bad shape would reach C, and an empty batch crashes it
        if np.shape(states) != (n, t.nq + t.nv) or np.shape(actions) != (n, t.act_dim):
            raise ValueError(f"{t.name}: simulate needs states [n, {t.nq + t.nv}] and actions [n, {t.act_dim}] of "
                             f"one n, got {np.shape(states)} and {np.shape(actions)}")
        if n == 0:
            return np.empty((0, t.nq + t.nv)), np.zeros(0, dtype=bool)
        init = np.empty((n, self._nstate))
        init[:] = self._template
        init[:, 0] = _START_TIME
        init[:, self._qpos_at:self._qvel_at + t.nv] = states
        control = np.empty((n, t.frame_skip, t.act_dim))
        control[:] = actions[:, None, :]
        out = np.empty((n, t.frame_skip, self._nstate))
        if len(self._models) != n:
            self._models = [self.model] * n
        # zero warm start for every row (initial_warmstart=None), see the module docstring
        self._pool.rollout(self._models, self._datas, init, control, nstep=t.frame_skip, skip_checks=True,
                           state=out, sensordata=self._no_sensors(n))
        last = out[:, -1]
        nxt = np.ascontiguousarray(last[:, self._qpos_at:self._qvel_at + t.nv])  # not a view pinning `out`
        diverged = (last[:, 0] < _START_TIME) | ~np.isfinite(nxt).all(axis=1)
        return nxt, diverged

    def _no_sensors(self, n: int) -> np.ndarray:
        # these models have no sensors; skip_checks wants an output array all the same
        return np.empty((n, self.task.frame_skip, self.model.nsensordata))

    def step(self, states, actions, rng=None):
        t = self.task
        nxt, diverged = self.simulate(states, actions)
        qpos, qvel = t.split_state(nxt)
        terms = t.reward_terms(states[:, 0], qpos, qvel, actions)
        rew = terms.pop("reward").astype(np.float64)
        term = t.termination_from_state(qpos, qvel)
        if diverged.any():
            nxt[diverged] = states[diverged]
            rew[diverged] = 0.0
            term = term | diverged
            for val in terms.values():
                val[diverged] = 0.0
        info = {"diverged": diverged, **terms}
        return nxt, rew, term, info

    def info_keys(self) -> tuple[str, ...]:
        """The keys `step` puts in its info."""
        survive = ("reward_survive",) if self.task.has_healthy_term else ()
        return ("diverged", "x_velocity", "reward_forward", "reward_ctrl", *survive)

    def edge_of_reach(self, next_states, k, starts):
        return None  # unknown for the simulator


class OracleRolloutVectorEnv(TruncatedRolloutVectorEnv):
    """The generic k-step rollout env over the oracle, with the full state in every info:
    `info["qpos"]`, `info["qvel"]` of the current (after step: next) state of every env, done or not."""

    def _with_state(self, info: dict) -> dict:
        qpos, qvel = self.dynamics.task.split_state(self._states)
        info["qpos"], info["qvel"] = qpos.copy(), qvel.copy()
        info["_qpos"], info["_qvel"] = np.ones(self.num_envs, dtype=bool), np.ones(self.num_envs, dtype=bool)
        return info

    def step(self, actions):
        obs, rew, term, trunc, info = super().step(actions)
        # a step with every env already done runs no dynamics: keep the info keys all the same
        for key in self.dynamics.info_keys():
            if key not in info:
                info[key] = np.zeros(self.num_envs, dtype=bool if key == "diverged" else np.float64)
                info[f"_{key}"] = np.zeros(self.num_envs, dtype=bool)  # valid for no env
        return obs, rew, term, trunc, self._with_state(info)

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return obs, self._with_state(info)

    def close(self, **kwargs):
        self.dynamics.close()
        super().close(**kwargs)


# ----------------------------------------------------------------------------- entry points
def _starts_for(task: TaskSpec, dataset_id: str | None, starts: StartStates | None,
                dynamics: MujocoOracleDynamics) -> StartStates:
    if dataset_id is not None and starts is not None:
        raise ValueError("give either dataset_id or starts, not both")
    if starts is not None:
        return starts
    if dataset_id is None:
        return V5ResetStarts(task, dynamics.init_qpos)
    if task_from_dataset_id(dataset_id) != task:
        raise ValueError(f"dataset {dataset_id!r} is not a {task.gym_id} dataset")
    return ArrayStarts(dataset_start_states(dataset_id, task))


def make_oracle_vector_env(num_envs: int = 1, task: TaskSpec | str = "hopper", dataset_id: str | None = None,
                           rollout_length: int = 5, num_threads: int | None = None,
                           starts: StartStates | None = None, render_mode: str | None = None
                           ) -> OracleRolloutVectorEnv:
    """Vector entry point of `eor/{Hopper,HalfCheetah,Walker2d}Oracle-v0`.

    ## Description
    `num_envs` k-step rollouts in the true MuJoCo simulator of a Gymnasium v5 task, batched with
    `mujoco.rollout` over `num_threads` threads: the "Oracle" dynamics of the RAVL paper's table 1.
    One step is bit-identical to `env.reset(); env.unwrapped.set_state(qpos, qvel); env.step(a)` of
    the v5 env (zero solver warm start per step; see :mod:`eor_envs.mujoco.oracle`).
    ## Action Space
    As v5: `Box(-1, 1, (act_dim,), float32)` (3 for Hopper, 6 otherwise). Not clipped: MuJoCo clamps
    the control, the control cost uses the action as given. Wrong shape or NaN/inf: ValueError.
    ## Observation Space
    As v5: `Box(-inf, inf, (obs_dim,), float64)` = concat(qpos[1:], qvel), qvel clipped to [-10, 10]
    for Hopper and Walker2d. The full state is in `info["qpos"]` (root x included), `info["qvel"]`.
    ## Rewards
    As v5: forward_reward_weight * dx/dt + healthy_reward * is_healthy(next) - ctrl_cost_weight * |a|^2
    (HalfCheetah: no healthy term). Terms in `info["reward_forward"]`, `"reward_ctrl"`, `"reward_survive"`.
    ## Starting State
    Uniform draws from the states (qpos, qvel) of the transitions of `dataset_id` (a Minari dataset
    whose steps carry `infos["qpos"]`, `infos["qvel"]`), or from `starts`, or v5's reset distribution
    when neither is given; or explicit states `reset(options={"qpos": [n, nq], "qvel": [n, nv]})`.
    Draws are seeded by `reset(seed=...)`.
    ## Episode End
    Terminated as v5 (Hopper, Walker2d unhealthy; HalfCheetah never) or when the simulator diverged
    (`info["diverged"]`: state kept, reward 0); truncated after `rollout_length` steps. Autoreset is
    disabled: done envs stay done until reset (`options={"reset_mask": m}` resets some).
    `info["rollout_step"]` is the step t (1..k) of each env's rollout.
    ## Arguments
    `num_envs`, `task` ("hopper", "halfcheetah", "walker2d" or a v5 id), `dataset_id`,
    `rollout_length` (k, default 5), `num_threads` (default: the usable cores), `starts` (a sampler).
    """
    refuse_render_mode(render_mode)
    spec = get_task(task)
    dynamics = MujocoOracleDynamics(spec, num_threads)
    return OracleRolloutVectorEnv(dynamics, _starts_for(spec, dataset_id, starts, dynamics), num_envs,
                                  rollout_length)


def make_oracle_env(task: TaskSpec | str = "hopper", dataset_id: str | None = None, rollout_length: int = 5,
                    num_threads: int | None = 1, starts: StartStates | None = None,
                    render_mode: str | None = None) -> SingleRolloutEnv:
    """Entry point of the oracle envs for `gym.make`: the vector env of one (one thread by default)."""
    return SingleRolloutEnv(make_oracle_vector_env(1, task, dataset_id, rollout_length, num_threads, starts),
                            render_mode)


make_oracle_env.__doc__ += "\n" + make_oracle_vector_env.__doc__
