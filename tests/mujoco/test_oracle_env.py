"""The registered oracle envs: Gymnasium API, truncated-rollout semantics, bad input, divergence, pickling."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from oracle_helpers import dataset_like_states

import eor_envs  # noqa: F401  (registers the ids)
from eor_envs.mujoco.oracle import MujocoOracleDynamics, OracleRolloutVectorEnv, make_oracle_vector_env
from eor_envs.mujoco.tasks import get_task

IDS = {"hopper": "eor/HopperOracle-v0", "halfcheetah": "eor/HalfCheetahOracle-v0",
       "walker2d": "eor/Walker2dOracle-v0"}


def test_check_env_single_form(task):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite observation bounds, as in v5
        env = gym.make(IDS[task])
        check_env(env.unwrapped)
    assert env.observation_space.shape == (get_task(task).obs_dim,)


def test_make_vec_gives_the_native_vector_env(task):
    env = gym.make_vec(IDS[task], num_envs=3, rollout_length=2)
    assert isinstance(env, OracleRolloutVectorEnv) and env.dynamics.task is get_task(task)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, get_task(task).obs_dim) and info["qpos"].shape == (3, get_task(task).nq)
    np.testing.assert_array_equal(obs, env.dynamics.task.observe(info["qpos"], info["qvel"]))


def test_seeded_resets_and_rollouts_are_reproducible(task):
    spec = get_task(task)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(5, 8, spec.act_dim))

    def run(seed):
        env = make_oracle_vector_env(8, task, num_threads=1)
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in actions]
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3)[0], run(4)[0])


def test_thread_count_does_not_change_results(task):
    spec = get_task(task)
    qpos, qvel = dataset_like_states(task, 40, seed=7)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(40, spec.act_dim))
    dyn1, dyn2 = MujocoOracleDynamics(task, 1), MujocoOracleDynamics(task, 2)
    states = dyn1.validate_states(qpos, qvel)
    for a, b in zip(dyn1.step(states, actions), dyn2.step(states, actions), strict=True):
        if isinstance(a, dict):
            for key in a:
                np.testing.assert_array_equal(a[key], b[key])
        else:
            np.testing.assert_array_equal(a, b)


def test_truncated_after_k_and_done_envs_stay_done():
    env = make_oracle_vector_env(4, "hopper", rollout_length=3, num_threads=1)
    qpos, qvel = dataset_like_states("hopper", 4, seed=2)
    qpos[0, 1] = 0.5  # below the healthy height: terminates at the first step
    env.reset(options={"qpos": qpos, "qvel": qvel})
    zeros = np.zeros((4, 3))
    obs1, rew1, term1, trunc1, info1 = env.step(zeros)
    assert term1[0] and info1["rollout_step"][0] == 1
    for _ in (2, 3):
        obs, rew, term, trunc, info = env.step(zeros)
        assert term[0] and rew[0] == 0 and info["rollout_step"][0] == 1
        np.testing.assert_array_equal(obs[0], obs1[0])
        np.testing.assert_array_equal(info["qpos"][0], info1["qpos"][0])  # the state it stopped in
    assert trunc[1:].all() and (info["rollout_step"][1:] == 3).all()
    obs, rew, term, trunc, info = env.step(zeros)  # all done: nothing runs, the info keys stay
    assert set(info) == set(info1) and (rew == 0).all()
    env.reset(options={"reset_mask": np.array([True, False, False, False])})
    assert env.step(zeros)[4]["rollout_step"].tolist() == [1, 3, 3, 3]


@pytest.mark.parametrize("bad, match", [
    (np.zeros((4, 2)), r"shape \[4, 3\]"),
    (np.zeros((3, 3)), r"shape \[4, 3\]"),
    (np.zeros(3), r"shape \[4, 3\]"),
    (np.array([[np.nan, 0, 0]] * 4), "finite"),
    (np.array([[0, np.inf, 0]] * 4), "finite"),
    (np.array([["a", "b", "c"]] * 4), "real numbers, got dtype <U1"),
])
def test_bad_actions_raise(bad, match):
    env = make_oracle_vector_env(4, "hopper", num_threads=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)


@pytest.mark.parametrize("options, match", [
    ({"qpos": np.zeros((2, 5)), "qvel": np.zeros((2, 6))}, r"qpos must have shape \[2, 6\]"),
    ({"qpos": np.zeros((2, 6)), "qvel": np.zeros((2, 9))}, r"qvel must have shape \[2, 6\]"),
    ({"qpos": np.zeros((3, 6)), "qvel": np.zeros((3, 6))}, r"qpos must have shape \[2, 6\]"),
    ({"qpos": np.zeros((2, 6))}, "both"),
    ({"qpos": np.full((2, 6), np.nan), "qvel": np.zeros((2, 6))}, "finite"),
    ({"qpos": np.zeros((2, 6)), "qvel": np.zeros((2, 6)), "states": 1}, "unknown reset options"),
    ({"states": np.zeros((2, 12))}, "unknown reset options"),
])
def test_bad_reset_states_raise(options, match):
    env = make_oracle_vector_env(2, "hopper", num_threads=1)
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_diverging_state_is_flagged_and_terminated(task, capfd):
    spec = get_task(task)
    qpos, qvel = dataset_like_states(task, 3, seed=4)
    qvel[1] = 1e11  # beyond mjMAXVAL: MuJoCo would silently reset this simulation to qpos0
    actions = np.zeros((3, spec.act_dim))
    env = make_oracle_vector_env(3, task, num_threads=1)
    obs0, _ = env.reset(options={"qpos": qpos, "qvel": qvel})
    obs, rew, term, trunc, info = env.step(actions)
    assert info["diverged"].tolist() == [False, True, False]
    assert term[1] and rew[1] == 0.0
    np.testing.assert_array_equal(obs[1], obs0[1])  # pre-step state kept, not MuJoCo's reset state
    np.testing.assert_array_equal(info["qvel"][1], qvel[1])
    alone = make_oracle_vector_env(2, task, num_threads=1)  # the other rows are unaffected
    alone.reset(options={"qpos": qpos[[0, 2]], "qvel": qvel[[0, 2]]})
    np.testing.assert_array_equal(alone.step(actions[:2])[0], obs[[0, 2]])
    assert "unstable" in capfd.readouterr().err  # MuJoCo's own warning


def test_pickled_env_continues_identically():
    env = make_oracle_vector_env(5, "walker2d", num_threads=2)
    env.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(2, 5, 6))
    env.step(actions[0])
    clone = pickle.loads(pickle.dumps(env))
    for a, b in zip(env.step(actions[1]), clone.step(actions[1]), strict=True):
        if isinstance(a, dict):
            assert set(a) == set(b)
            for key in a:
                np.testing.assert_array_equal(a[key], b[key])
        else:
            np.testing.assert_array_equal(a, b)
    single = pickle.loads(pickle.dumps(gym.make("eor/HopperOracle-v0")))
    assert single.reset(seed=0)[0].shape == (11,)


def test_dataset_and_starts_are_exclusive():
    from eor_envs.rollout import ArrayStarts
    with pytest.raises(ValueError, match="either"):
        make_oracle_vector_env(1, "hopper", dataset_id="eor/hopper/x-v0", starts=ArrayStarts(np.zeros((1, 12))))
    with pytest.raises(ValueError, match="not a Hopper-v5 dataset"):
        make_oracle_vector_env(1, "hopper", dataset_id="eor/walker2d/random-v0")
    with pytest.raises(ValueError, match="unknown MuJoCo task"):
        make_oracle_vector_env(1, "ant")


def test_closed_env_refuses_to_step():
    env = make_oracle_vector_env(2, "hopper", num_threads=2)
    env.reset(seed=0)
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        env.step(np.zeros((2, 3)))


def test_without_dataset_starts_follow_v5_reset_distribution(task):
    spec = get_task(task)
    env = make_oracle_vector_env(4000, task, num_threads=1)
    _, info = env.reset(seed=0)
    init_qpos = env.dynamics.init_qpos
    noise = {"hopper": 5e-3, "walker2d": 5e-3, "halfcheetah": 0.1}[task]
    dq = info["qpos"] - init_qpos
    assert np.abs(dq).max() <= noise and np.abs(dq).max() > 0.9 * noise  # U(-s, s) around init_qpos
    if task == "halfcheetah":  # v5: init_qvel + s * N(0, 1)
        assert abs(info["qvel"].std() - noise) < 0.01 and np.abs(info["qvel"]).max() > noise
    else:
        assert np.abs(info["qvel"]).max() <= noise
    assert not spec.termination_from_state(info["qpos"], info["qvel"]).any()


def test_num_threads_is_a_bounded_integer():
    """One MjData per thread: a typo of 10**6 would exhaust memory before any error."""
    from eor_envs.mujoco.oracle import default_num_threads
    for bad, words in ((10**6, "num_threads must be in"), (2.5, "got float"), ("2", "got str"), (0, "in \\[1,")):
        with pytest.raises(ValueError, match=words):
            make_oracle_vector_env(2, "hopper", num_threads=bad)
    make_oracle_vector_env(2, "hopper", num_threads=4 * default_num_threads()).close()


def test_actions_whose_control_cost_overflows_are_refused():
    """Finite, but sum(a^2) is inf in the action's dtype: v5 arithmetic would give the reward -inf silently."""
    env = make_oracle_vector_env(2, "hopper", num_threads=1)
    env.reset(seed=0)
    for a in (np.array([[1e20, 0, 0], [0, 0, 0]], np.float32), np.array([[0, 0, 0], [1e200, 0, 0]])):
        with pytest.raises(ValueError, match="actions too large: the control cost"):
            env.step(a)
    _, rew, *_ = env.step(np.array([[1e3, 0, 0], [0, 0, 0]], np.float32))  # large but finite: v5's cost
    assert np.isfinite(rew).all()
    env.close()


def test_the_batched_dynamics_step_an_empty_batch_and_refuse_mismatched_shapes():
    """mujoco.rollout runs with skip_checks: an empty batch crashed the interpreter, a [1, 3] action broadcast."""
    dyn = MujocoOracleDynamics("hopper", num_threads=1)
    try:
        nxt, rew, term, info = dyn.step(np.zeros((0, 12)), np.zeros((0, 3), np.float32))
        assert nxt.shape == (0, 12) and rew.shape == term.shape == info["diverged"].shape == (0,)
        with pytest.raises(ValueError, match=r"states \[n, 12\] and actions \[n, 3\] of one n, got \(5, 12\) and"):
            dyn.step(np.zeros((5, 12)), np.zeros((1, 3)))
    finally:
        dyn.close()
