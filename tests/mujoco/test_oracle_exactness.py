"""One oracle step equals Gymnasium v5's `set_state` + `step` (observation, reward, terminated, info)."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_helpers import dataset_like_states, gym_env

from eor_envs.mujoco.oracle import make_oracle_vector_env
from eor_envs.mujoco.tasks import get_task

N = 60
TOL = 1e-9  # the bound; the measured difference is exactly 0 (zero warm start, see oracle.py)


def _gym_step(env, qpos, qvel, action):
    env.reset(seed=0)  # a fresh MjData: zero solver warm start, as every oracle step
    env.set_state(qpos, qvel)
    return env.step(action)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_one_step_matches_gymnasium(task, dtype):
    spec = get_task(task)
    qpos, qvel = dataset_like_states(task, N, seed=1)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.3, 1.3, size=(N, spec.act_dim)).astype(dtype)  # some beyond ctrlrange
    env = make_oracle_vector_env(N, task, num_threads=2)
    obs0, info0 = env.reset(options={"qpos": qpos, "qvel": qvel})
    obs, rew, term, trunc, info = env.step(actions)
    genv = gym_env(task)
    terminated_seen = 0
    for i in range(N):
        g_obs, g_rew, g_term, _, g_info = _gym_step(genv, qpos[i], qvel[i], actions[i])
        assert np.max(np.abs(obs[i] - g_obs)) <= TOL
        assert abs(rew[i] - g_rew) <= TOL
        assert bool(term[i]) == g_term
        np.testing.assert_array_equal(info["qpos"][i], genv.data.qpos)
        np.testing.assert_array_equal(info["qvel"][i], genv.data.qvel)
        for key in ("x_velocity", "reward_forward", "reward_ctrl", "reward_survive"):
            if key in g_info:
                assert abs(info[key][i] - g_info[key]) <= TOL, key
        terminated_seen += g_term
    assert not info["diverged"].any() and not trunc.any()
    np.testing.assert_array_equal(info0["qpos"], qpos)
    if spec.terminate_when_unhealthy:
        assert 0 < terminated_seen < N, "the states should cover both healthy and falling cases"


def test_stale_warm_start_differs_only_at_solver_tolerance(task):
    """A Gymnasium env that has stepped before keeps a stale warm start: not bit-equal, but close."""
    spec = get_task(task)
    qpos, qvel = dataset_like_states(task, 20, seed=3)
    actions = np.random.default_rng(4).uniform(-1, 1, size=(20, spec.act_dim))
    env = make_oracle_vector_env(20, task, num_threads=1)
    env.reset(options={"qpos": qpos, "qvel": qvel})
    env.step(actions)
    genv = gym_env(task)
    genv.reset(seed=0)
    err = 0.0
    for i in range(20):
        genv.set_state(qpos[i], qvel[i])  # no reset: warm start left over from the previous step
        genv.step(actions[i])
        err = max(err, np.abs(np.r_[genv.data.qpos, genv.data.qvel] - env.states[i]).max())
    assert err < 1e-9


def test_k_steps_track_a_gymnasium_episode(task):
    """k oracle steps vs k consecutive Gymnasium steps (whose warm start carries over)."""
    spec = get_task(task)
    k, n = 5, 12
    qpos, qvel = dataset_like_states(task, n, seed=5)
    actions = np.random.default_rng(6).uniform(-1, 1, size=(k, n, spec.act_dim))
    env = make_oracle_vector_env(n, task, rollout_length=k, num_threads=1)
    env.reset(options={"qpos": qpos, "qvel": qvel})
    steps = [env.step(actions[t]) for t in range(k)]
    genv = gym_env(task)
    err = 0.0
    for i in range(n):
        genv.reset(seed=0)
        genv.set_state(qpos[i], qvel[i])
        for t in range(k):
            g_obs, _, g_term, _, _ = genv.step(actions[t, i])
            obs, _, term, _, _ = steps[t]
            err = max(err, np.abs(obs[i] - g_obs).max())
            assert bool(term[i]) == g_term
            if g_term:
                break  # the oracle env stays done from here until reset
    assert err < 1e-8
