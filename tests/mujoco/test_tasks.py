"""Task specs against Gymnasium v5: layout, observations, and termination on both sides of each threshold."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_helpers import dataset_like_states, gym_env

from eor_envs.mujoco.tasks import TASKS, get_task, task_from_dataset_id

EPS = 1e-9


def test_spec_matches_the_gymnasium_env(task):
    spec, env = get_task(task), gym_env(task)
    assert (spec.nq, spec.nv) == (env.model.nq, env.model.nv)
    assert spec.obs_dim == env.observation_space.shape[0]
    assert spec.act_dim == env.action_space.shape[0]
    assert spec.frame_skip == env.frame_skip and spec.dt == env.dt
    assert spec.timestep == env.model.opt.timestep
    assert spec.ctrl_cost_weight == env._ctrl_cost_weight
    assert spec.forward_reward_weight == env._forward_reward_weight
    for field in ("healthy_z_range", "healthy_angle_range", "healthy_state_range"):
        assert getattr(spec, field) == getattr(env, "_" + field, None), field


def test_get_task_names_and_ids():
    assert get_task("Hopper-v5") is get_task("hopper") is TASKS["hopper"]
    assert get_task("HalfCheetah-v5").name == "halfcheetah" and get_task("half_cheetah").name == "halfcheetah"
    assert task_from_dataset_id("eor/walker2d/medexp-v0").gym_id == "Walker2d-v5"
    with pytest.raises(ValueError, match="unknown MuJoCo task"):
        get_task("ant")
    with pytest.raises(ValueError, match="cannot tell"):
        task_from_dataset_id("eor/gridworld/random-v0")
    with pytest.raises(AttributeError):
        get_task("hopper").frame_skip = 1  # frozen


def test_observe_and_back(task):
    spec, env = get_task(task), gym_env(task)
    qpos, qvel = dataset_like_states(task, 30, seed=0)
    obs = spec.observe(qpos, qvel)
    for i in range(len(qpos)):
        env.set_state(qpos[i], qvel[i])
        np.testing.assert_array_equal(obs[i], env._get_obs())
    q2, v2 = spec.state_from_obs(obs, x_position=qpos[:, 0])
    np.testing.assert_array_equal(q2, qpos)
    unclipped = np.abs(qvel).max(axis=1) <= (spec.obs_velocity_clip or np.inf)
    if spec.obs_velocity_clip:
        assert unclipped.any() and not unclipped.all()  # both cases occur
    np.testing.assert_array_equal(v2[unclipped], qvel[unclipped])


def _threshold_states(task):
    """States at, just inside and just outside every health threshold of the task (a healthy base)."""
    spec, env = get_task(task), gym_env(task)
    base_q, base_v = env.init_qpos.copy(), env.init_qvel.copy()
    cases = [(base_q, base_v)]
    bounds = []
    if spec.healthy_z_range:
        bounds += [("qpos", 1, b) for b in spec.healthy_z_range if np.isfinite(b)]
    if spec.healthy_angle_range:
        bounds += [("qpos", 2, b) for b in spec.healthy_angle_range]
    if spec.healthy_state_range or not spec.terminate_when_unhealthy:
        lo, hi = spec.healthy_state_range or (-100.0, 100.0)  # HalfCheetah: extreme states never terminate
        bounds += [("qpos", 3, lo), ("qpos", spec.nq - 1, hi), ("qvel", 0, hi), ("qvel", spec.nv - 1, lo)]
    for where, idx, b in bounds:
        for value in (b - EPS, b, b + EPS, np.nextafter(b, -np.inf), np.nextafter(b, np.inf)):
            q, v = base_q.copy(), base_v.copy()
            (q if where == "qpos" else v)[idx] = value
            cases.append((q, v))
    return np.array([c[0] for c in cases]), np.array([c[1] for c in cases])


def test_termination_from_state_matches_v5_at_every_threshold(task):
    spec, env = get_task(task), gym_env(task)
    qpos, qvel = _threshold_states(task)
    ours = spec.termination_from_state(qpos, qvel)
    v5 = []
    for q, v in zip(qpos, qvel, strict=True):
        env.set_state(q, v)
        v5.append((not env.is_healthy) and env._terminate_when_unhealthy if hasattr(env, "is_healthy") else False)
    np.testing.assert_array_equal(ours, v5)
    if spec.terminate_when_unhealthy:
        assert 0 < ours.sum() < len(ours)  # both sides of the thresholds are covered
    if spec.has_healthy_term:
        np.testing.assert_array_equal(spec.is_healthy(qpos, qvel), ~ours)


def test_termination_from_obs_agrees_on_observable_states(task):
    spec = get_task(task)
    qpos, qvel = _threshold_states(task)
    obs = spec.observe(qpos, qvel)
    by_state = spec.termination_from_state(qpos, qvel)
    visible = np.abs(qvel).max(axis=1) < 100  # Hopper's |qvel| >= 100 is clipped out of the observation
    np.testing.assert_array_equal(spec.termination_from_obs(obs)[visible], by_state[visible])
    bad = obs[:2].copy()
    bad[0, -1], bad[1, 2] = np.nan, np.inf
    assert spec.termination_from_obs(bad).all()


def test_hopper_obs_state_range_is_abs_of_obs_not_abs_of_comparison():
    """OfflineRL-Kit writes `np.abs(next_obs[:, 1:] < 100)`, which never terminates on a large
    negative entry; v5 (and we) test -100 < s < 100."""
    spec = get_task("hopper")
    obs = spec.observe(*_threshold_states("hopper"))[:1].repeat(2, axis=0)
    obs[0, 3] = -150.0  # a learned model's prediction (not clipped)
    obs[1, 3] = 150.0
    assert spec.termination_from_obs(obs).all()


def test_reward_terms_match_v5_info(task):
    spec, env = get_task(task), gym_env(task)
    qpos, qvel = dataset_like_states(task, 10, seed=2)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(10, spec.act_dim)).astype(np.float32)
    for i in range(10):
        env.set_state(qpos[i], qvel[i])
        _, rew, _, _, info = env.step(actions[i])
        ours = spec.reward_terms(qpos[i:i + 1, 0], env.data.qpos[None], env.data.qvel[None], actions[i:i + 1])
        assert ours["reward"][0] == rew
        for key in ("x_velocity", "reward_forward", "reward_ctrl", "reward_survive"):
            assert (key in info) == (key in ours)
            if key in info:
                assert ours[key][0] == info[key], key
