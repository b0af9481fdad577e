"""Semantics of eor/GridWorld-v0 and eor/GridWorldRollout-v0 (and so of the generic rollout env)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import eor_envs  # noqa: F401  (registers the ids)
from eor_envs.gridworld import core
from eor_envs.rollout import ArrayStarts, BoxStarts


def test_evaluation_env_truncates_at_horizon_and_never_terminates():
    env = gym.make("eor/GridWorld-v0")
    obs, _ = env.reset(seed=0)
    assert np.all(np.abs(obs) <= 2)
    total = 0.0
    for t in range(30):
        obs, r, term, trunc, _ = env.step(np.array([1.0, 1.0], dtype=np.float32))
        total += r
        assert not term and trunc == (t == 29)
    assert 0 < total < 30


def test_evaluation_env_clips_actions_and_rejects_nan():
    env = gym.make("eor/GridWorld-v0").unwrapped
    env.reset(options={"states": [0.0, 0.0]})
    obs, *_ = env.step(np.array([5.0, -0.5]))
    np.testing.assert_array_equal(obs, [1.0, -0.5])
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3))  # the single env's shape, not the batch of one it steps internally
    with pytest.raises(ValueError, match=r"got \(1, 2\)"):
        env.step(np.zeros((1, 2)))
    vec = gym.make_vec("eor/GridWorld-v0", num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"index \(0, 1\)"):  # plain ints, not np.int64(...)
        vec.step(np.array([[0.0, np.inf], [0.0, 0.0]]))


def test_vector_evaluation_env_autoresets_next_step():
    vec = gym.make_vec("eor/GridWorld-v0", num_envs=3, horizon=2)
    vec.reset(seed=0)
    vec.step(np.zeros((3, 2)))
    _, _, _, trunc, _ = vec.step(np.zeros((3, 2)))
    assert trunc.all()
    obs, rew, _, trunc, _ = vec.step(np.zeros((3, 2)))  # NEXT_STEP autoreset: fresh starts, reward 0
    assert not trunc.any() and np.all(rew == 0) and np.all(np.abs(obs) <= 2)


def test_render_rgb_array_draws_reach_boxes():
    env = gym.make("eor/GridWorld-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape[2] == 3 and img.dtype == np.uint8
    red = (img[..., 0] > 200) & (img[..., 1] < 60)
    assert red.sum() > 100  # the k-step reach box outline


def test_vector_render_gives_one_frame_per_env():
    """Gymnasium's VectorEnv.render contract (RecordVideo and HumanRendering check it): a tuple of
    num_envs frames, each drawing its own env's position."""
    vec = gym.make_vec("eor/GridWorld-v0", num_envs=3, render_mode="rgb_array")
    assert len(vec.render()) == 3  # before any reset: the map alone
    vec.reset(options={"states": [[0.0, 0.0], [0.0, 0.0], [9.0, -9.0]]})
    frames = vec.render()
    assert isinstance(frames, tuple) and len(frames) == 3 and frames[0].ndim == 3
    assert np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[0], frames[2])


@pytest.mark.parametrize("k", [1, 5, 10])
def test_rollout_env_truncates_after_k_and_labels_edge_of_reach(k):
    vec = gym.make_vec("eor/GridWorldRollout-v0", num_envs=2000, rollout_length=k)
    obs, info = vec.reset(seed=0)
    assert np.all(info["rollout_step"] == 0)
    rng = np.random.default_rng(0)
    for t in range(1, k + 1):
        nxt, rew, term, trunc, info = vec.step(rng.choice([-1.0, 1.0], size=(2000, 2)))
        np.testing.assert_allclose(rew, core.reward(obs))  # reward at the state the action was taken in
        np.testing.assert_array_equal(info["edge_of_reach"], core.edge_of_reach(nxt, k))
        assert np.all(info["rollout_step"] == t) and not term.any()
        assert trunc.all() == (t == k) and trunc.any() == (t == k)
        assert info["edge_of_reach"].any() == (t == k)
        obs = nxt
    # autoreset disabled: done envs stay frozen with reward 0
    frozen, rew, _, trunc, info = vec.step(np.ones((2000, 2)))
    np.testing.assert_array_equal(frozen, obs)
    assert np.all(rew == 0) and trunc.all() and np.all(info["rollout_step"] == k)


def test_rollout_env_reset_from_given_states_and_reset_mask():
    vec = gym.make_vec("eor/GridWorldRollout-v0", num_envs=3, rollout_length=2)
    states = np.array([[0.0, 0.0], [1.0, 1.0], [11.5, 0.0]])
    obs, _ = vec.reset(options={"states": states})
    np.testing.assert_array_equal(obs, states)
    vec.step(np.ones((3, 2)))
    vec.step(np.ones((3, 2)))
    mask = np.array([True, False, False])
    obs, info = vec.reset(seed=1, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[1:], states[1:] + 2)
    assert np.all(np.abs(obs[0]) <= 2) and list(info["rollout_step"]) == [0, 2, 2]
    _, _, _, trunc, info = vec.step(np.zeros((3, 2)))
    assert list(info["rollout_step"]) == [1, 2, 2] and list(trunc) == [False, True, True]
    with pytest.raises(ValueError, match=r"shape \[3, 2\]"):
        vec.reset(options={"states": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="unknown reset options"):
        vec.reset(options={"qpos": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="rollout_length"):
        gym.make_vec("eor/GridWorldRollout-v0", num_envs=3, rollout_length=0)



@pytest.mark.parametrize("env_id", ["eor/GridWorld-v0", "eor/GridWorldRollout-v0"])
def test_a_reset_that_raises_leaves_the_env_as_it_was(env_id):
    """Every option is checked before the generator is seeded or drawn from, or the states replaced."""
    def run(bad_resets: bool):
        vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        vec.reset(seed=0)
        vec.step(np.ones((3, 2)))
        if bad_resets:
            for options in ({"typo": 1}, [1], "abc", {"states": np.full((3, 2), np.nan)},
                            {"reset_mask": np.array([1, 0, 2])}, {"reset_mask": np.ones(2, bool)}):
                with pytest.raises(ValueError):
                    vec.reset(seed=5, options=options)
        out = vec.step(np.ones((3, 2)))
        again = vec.reset()  # unseeded: continues the generator
        return out, again

    (obs, rew, _, trunc, info), (obs2, _) = run(True)
    (obs_ref, rew_ref, _, trunc_ref, info_ref), (obs2_ref, _) = run(False)
    np.testing.assert_array_equal(obs, obs_ref)
    np.testing.assert_array_equal(obs2, obs2_ref)
    np.testing.assert_array_equal(trunc, trunc_ref)
    if "rollout_step" in info:
        np.testing.assert_array_equal(info["rollout_step"], info_ref["rollout_step"])


def test_reset_options_name_their_form():
    vec = gym.make_vec("eor/GridWorldRollout-v0", num_envs=3)
    with pytest.raises(ValueError, match="reset options must be a dict, got list"):
        vec.reset(options=[1])
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"reset_mask must be a bool array of shape \[3\], got dtype int64"):
        vec.reset(options={"reset_mask": np.array([0, 1, 2])})
    with pytest.raises(ValueError, match=r"reset_mask must be a bool array of shape \[3\], got dtype bool and shape"):
        vec.reset(options={"reset_mask": np.ones(2, bool)})
    single = gym.make("eor/GridWorldRollout-v0")
    with pytest.raises(ValueError, match="reset options must be a dict, got str"):
        single.reset(options="abc")


def test_rollout_env_with_custom_start_samplers():
    box = gym.make_vec("eor/GridWorldRollout-v0", num_envs=500, rollout_length=3,
                       starts=BoxStarts([5.0, 5.0], [6.0, 6.0]))
    obs, _ = box.reset(seed=0)
    assert np.all((obs >= 5) & (obs <= 6))
    labels = [box.step(np.ones((500, 2)))[-1]["edge_of_reach"] for _ in range(3)]
    # relative to the sampler's box, 3 steps of +1 end 2-3 beyond it: edge of the 3-step reach set, which the
    # first two steps are not; relative to mu0's box [-2, 2]^2 those states would lie beyond any 3-step reach
    assert not labels[0].any() and not labels[1].any() and labels[2].all()
    fixed = np.array([[0.0, 1.0], [2.0, 3.0]])
    arr = gym.make_vec("eor/GridWorldRollout-v0", num_envs=50, starts=ArrayStarts(fixed))
    obs, info = arr.reset(seed=0)
    assert {tuple(o) for o in obs} <= {tuple(f) for f in fixed}
    _, _, _, _, info = arr.step(np.zeros((50, 2)))
    assert not info["edge_of_reach"].any()  # still at a start state: reachable at step 0
    # a finite start set (a dataset's states): exact labels from the union of its points' reach boxes
    apart = np.array([[0.0, 1.0], [20.0, 30.0]])  # too far apart for one's reach to cover the other's
    arr = gym.make_vec("eor/GridWorldRollout-v0", num_envs=50, rollout_length=3, starts=ArrayStarts(apart))
    arr.reset(seed=0)
    labels = [arr.step(np.ones((50, 2)))[-1]["edge_of_reach"] for _ in range(3)]
    assert not labels[0].any() and not labels[1].any() and labels[2].all()
    arr = gym.make_vec("eor/GridWorldRollout-v0", num_envs=50, rollout_length=3, starts=ArrayStarts(fixed))
    arr.reset(seed=0)
    labels = [arr.step(np.ones((50, 2)))[-1]["edge_of_reach"] for _ in range(3)]
    # from (0, 1), three steps of +1 end at (3, 4): 1 from the start (2, 3), so reachable at step 1: not the edge
    assert labels[2].any() and not labels[2].all() and not labels[0].any()
    obs, _ = arr.reset(options={"states": np.tile([[2.0, 3.0]], (50, 1))})
    for _ in range(3):
        obs, _, _, _, info = arr.step(np.tile([[1.0, 0.0]], (50, 1)))
    # (5, 3) is 3 from (2, 3) in the sup norm and 5 from (0, 1): reachable at step 3, not before, so on the edge
    assert (obs == [5.0, 3.0]).all() and info["edge_of_reach"].all()


def test_single_rollout_env_is_a_vector_env_of_one():
    env = gym.make("eor/GridWorldRollout-v0", rollout_length=2)
    obs, info = env.reset(seed=0, options={"states": [11.0, 0.0]})
    assert info["rollout_step"] == 0
    obs, r, term, trunc, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
    assert info["rollout_step"] == 1 and not trunc and not info["edge_of_reach"]
    obs, r, term, trunc, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
    assert trunc and not term and info["rollout_step"] == 2


@pytest.mark.parametrize("make", [lambda: gym.make("eor/GridWorld-v0").unwrapped,
                                  lambda: gym.make_vec("eor/GridWorld-v0", num_envs=3,
                                                       vectorization_mode="vector_entry_point"),
                                  lambda: gym.make_vec("eor/GridWorldRollout-v0", num_envs=3,
                                                       vectorization_mode="vector_entry_point")],
                         ids=["single", "vector", "rollout"])
def test_editing_a_returned_observation_does_not_move_the_env(make):
    env = make()
    obs, _ = env.reset(seed=0)
    start = obs.copy()
    obs += 100.0  # e.g. a caller normalising in place
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    nxt = env.step(zero)[0]
    np.testing.assert_array_equal(nxt, start)
    nxt -= 7.0
    np.testing.assert_array_equal(env.step(zero)[0], start)


def test_single_evaluation_env_does_not_autoreset():
    env = gym.make("eor/GridWorld-v0", horizon=2).unwrapped
    env.reset(seed=0)
    env.step(np.zeros(2))
    assert env.step(np.zeros(2))[3]  # truncated at H = 2
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step(np.zeros(2))  # the vector core would start a new episode here; a single env refuses
    env.reset(seed=1)
    env.step(np.zeros(2))
    # the episodes draw from the core's generator, which `np_random` is
    env.np_random = np.random.default_rng(5)
    a = env.reset()[0]
    env.np_random = np.random.default_rng(5)
    np.testing.assert_array_equal(env.reset()[0], a)


def test_bad_reset_options_and_samplers_are_refused():
    vec = gym.make_vec("eor/GridWorldRollout-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"unknown reset options \['state'\]"):
        vec.reset(options={"states": np.zeros((2, 2)), "state": 1})  # a typo beside the states
    with pytest.raises(ValueError, match="observations of shape"):
        gym.make_vec("eor/GridWorldRollout-v0", num_envs=2, starts=ArrayStarts([[1.0], [2.0]]))
    with pytest.raises(ValueError, match="finite"):
        ArrayStarts([[np.nan, 0.0]])
    for bad in ([[1 + 5j, 2.0]], [[True, False]]):  # complex would lose its imaginary part, bools read as 0/1
        with pytest.raises(ValueError, match="start states must be real numbers"):
            ArrayStarts(bad)
    with pytest.raises(ValueError, match="invalid start box"):
        BoxStarts(-2, 2)  # a scalar box: corners must be points
    from eor_envs.gridworld.env import GridWorldEnv
    with pytest.raises(ValueError, match="render_mode"):
        GridWorldEnv(render_mode="ansi")  # (gym.make wraps "human" in HumanRendering, Gymnasium's way)


def test_done_rollouts_are_not_labelled_edge_of_reach():
    vec = gym.make_vec("eor/GridWorldRollout-v0", num_envs=2, rollout_length=1, vectorization_mode="vector_entry_point")
    vec.reset(options={"states": [[2.5, 0.0], [0.0, 0.0]]})
    info = vec.step(np.zeros((2, 2)))[-1]
    assert info["edge_of_reach"].tolist() == [True, False]
    again = vec.step(np.zeros((2, 2)))  # both done: no transition, so no edge-of-reach next state
    assert again[3].all() and not again[-1]["edge_of_reach"].any()


@pytest.mark.parametrize("bad", [{"max_step": np.nan}, {"goal": (np.nan, 0.0)}, {"start_low": (np.nan, 0.0)},
                                 {"horizon": 2.5}, {"goal": (1.0, 2.0, 3.0)}])
def test_grid_world_params_refuse_non_finite_or_fractional_values(bad):
    with pytest.raises(ValueError):
        core.GridWorldParams(**bad)


def test_reach_tests_agree_on_box_boundaries_for_inexact_parameters():
    # a start box and step size that are not binary fractions: reachable_at and edge_of_reach share arithmetic
    p = core.GridWorldParams(start_low=(-0.3, -0.3), start_high=(0.4, 0.4), max_step=0.1)
    xs = np.round(np.arange(-1.5, 1.6, 0.1), 10)
    pts = np.stack([np.repeat(xs, len(xs)), np.tile(xs, len(xs))], axis=1)
    for k in (1, 2, 3, 5, 10):
        np.testing.assert_array_equal(core.edge_of_reach(pts, k, p),
                                      core.reachable_at(pts, k, p) & ~core.reachable_at(pts, k - 1, p))


def test_the_single_env_docstring_is_the_vector_one_rewritten_for_one_env():
    """GridWorldEnv's docstring is derived by text replacement: an edit of the vector one must keep it right."""
    from eor_envs.gridworld.env import GridWorldEnv, GridWorldVectorEnv

    single, vector = GridWorldEnv.__doc__, GridWorldVectorEnv.__doc__
    assert "NEXT_STEP" in vector and "frame per env" in vector and "num_envs" in vector
    assert "ResetNeeded" in single
    assert not any(word in single for word in ("NEXT_STEP", "frame per env", "num_envs", "seed + i"))


@pytest.mark.parametrize("make, kwargs, words", [
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": 2.5}, "num_envs must be an integer >= 1, got float"),
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": "3"}, "num_envs must be an integer >= 1, got str"),
    (gym.make_vec, {"id": "eor/GridWorldRollout-v0", "num_envs": 2, "rollout_length": True},
     "rollout_length must be an integer >= 1, got bool"),
    (gym.make_vec, {"id": "eor/GridWorldRollout-v0", "num_envs": 2, "rollout_length": float("nan")},
     "rollout_length must be an integer >= 1, got float"),
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": 2, "goal": "ab"}, "goal must be a pair of numbers"),
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": 2, "goal": 5}, "goal must be a pair of numbers"),
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": 2, "goal": (None, 1)}, "goal must be a pair of numbers"),
    (gym.make_vec, {"id": "eor/GridWorld-v0", "num_envs": 2, "goal": np.zeros((2, 2))}, "goal must be a pair"),
    (gym.make_vec, {"id": "eor/GridWorldRollout-v0", "num_envs": 2, "starts": np.zeros((3, 2))},
     "starts must be a start-state sampler .* ArrayStarts"),
])
def test_bad_constructor_arguments_are_named(make, kwargs, words):
    """int() would silently round 2.5, parse "3" and take True as 1; a bare array is not a sampler."""
    with pytest.raises(ValueError, match=words):
        make(**{"vectorization_mode": "vector_entry_point", **kwargs})


def test_the_single_env_names_a_bad_start_state_in_its_own_shapes():
    env = gym.make("eor/GridWorld-v0")
    with pytest.raises(ValueError, match=r"got nan at index 0$"):  # not the batch's (0, 0)
        env.reset(options={"states": [np.nan, 0.0]})
