"""The grid-world core: dynamics, reward, bad input, exact reach sets, true values, reference scores."""

from __future__ import annotations

import numpy as np
import pytest

from eor_envs.gridworld import core, values
from eor_envs.gridworld.core import DEFAULT_PARAMS, GridWorldParams


def test_step_adds_clipped_action_and_reward_is_at_current_state():
    s = np.array([[0.0, 0.0], [4.0, 8.0]])
    a = np.array([[0.5, -3.0], [7.0, 0.25]])
    np.testing.assert_array_equal(core.step(s, a), [[0.5, -1.0], [5.0, 8.25]])
    np.testing.assert_allclose(core.reward(s), [np.exp(-0.5 * (16 + 64)), 1.0])


@pytest.mark.parametrize("bad, match", [
    (np.zeros((3, 3)), r"shape \[3, 2\]"),
    (np.zeros(2), r"shape \[3, 2\]"),
    (np.zeros((4, 2)), r"shape \[3, 2\]"),
    (np.array([[0.0, np.nan]] * 3), "finite"),
    (np.array([[np.inf, 0.0]] * 3), "finite"),
])
def test_bad_actions_raise_naming_the_problem(bad, match):
    with pytest.raises(ValueError, match=match):
        core.validate_actions(bad, 3)


def test_optimal_actions_point_at_goal_within_bounds():
    s = np.array([[0.0, 0.0], [4.0, 8.0], [4.5, 7.9]])
    np.testing.assert_allclose(core.optimal_actions(s), [[1, 1], [0, 0], [-0.5, 0.1]])


@pytest.mark.parametrize("k", [1, 2, 5, 10, 17])
def test_edge_of_reach_is_the_shell_between_boxes(k):
    rng = np.random.default_rng(k)
    s = rng.uniform(-k - 4, k + 4, size=(20_000, 2))
    inf_norm = np.abs(s).max(axis=1)
    expected = (inf_norm > 2 + k - 1) & (inf_norm <= 2 + k)
    np.testing.assert_array_equal(core.edge_of_reach(s, k), expected)
    # the paper's k = 10 case, on the exact boundaries
    if k == 10:
        np.testing.assert_array_equal(core.edge_of_reach(np.array([[11.0, 0], [11.0001, 0], [12.0, -12.0],
                                                                    [12.0001, 0]]), 10), [False, True, True, False])


def test_edge_of_reach_for_any_start_box():
    p = GridWorldParams(start_low=(0.0, 5.0), start_high=(1.0, 6.0))
    s = np.array([[3.5, 5.5], [4.0, 5.5], [4.01, 5.5], [0.5, 2.5], [0.5, 2.0]])
    np.testing.assert_array_equal(core.edge_of_reach(s, 3, p), [True, True, False, True, True])
    assert not core.edge_of_reach(np.array([[0.5, 5.5]]), 3, p)[0]


@pytest.mark.parametrize("k", [1, 3, 10])
def test_no_policy_reaches_the_shell_before_step_k(k):
    """Random and extreme (bang-bang) policies from mu0: no state at t < k is edge-of-reach."""
    rng = np.random.default_rng(0)
    s = core.sample_starts(rng, 50_000)
    for t in range(1, k + 1):
        a = rng.choice([-1.0, 1.0], size=s.shape) if t % 2 else rng.uniform(-1.5, 1.5, size=s.shape)
        s = core.step(s, a)
        assert core.reachable_at(s, t).all()
        if t < k:
            assert not core.edge_of_reach(s, k).any()
    assert core.edge_of_reach(s, k).any()  # and the shell is actually reached at step k


@pytest.mark.parametrize("k", [1, 4, 10])
def test_every_shell_state_is_reachable_at_step_k(k):
    """For each shell state, an explicit k-step path from a start state in mu0 reaches it exactly."""
    rng = np.random.default_rng(1)
    target = rng.uniform(-(2 + k), 2 + k, size=(20_000, 2))
    target = target[core.edge_of_reach(target, k)]
    assert len(target) > 100
    start = np.clip(target, -2.0, 2.0)  # in mu0's support
    a = (target - start) / k  # |a_i| <= 1 because the shell lies within k of the start box
    assert np.abs(a).max() <= 1.0
    s = start
    for _ in range(k):
        s = core.step(s, a)
    np.testing.assert_allclose(s, target, atol=1e-12)
    assert core.edge_of_reach(s, k).mean() > 0.999  # float rounding may nudge a handful onto the boundary


def test_monte_carlo_values_match_closed_form():
    """Zero policy: V(s) = R(s) / (1 - gamma) exactly; MC agrees within the stated tail tolerance."""
    s = np.array([[4.0, 8.0], [3.0, 7.5], [0.0, 0.0]])
    stay = lambda obs: np.zeros_like(obs)  # noqa: E731
    for tol in (1e-2, 1e-4):
        v = values.policy_value(stay, s, tail_tol=tol)
        np.testing.assert_allclose(v, core.reward(s) / (1 - 0.99), atol=tol)
    # the optimal policy from the goal stays there: V = 1/(1-gamma); Q at a step away loses one reward unit
    np.testing.assert_allclose(values.policy_value(values.optimal_policy, s[:1], tail_tol=1e-4), 100.0, atol=1e-4)
    q = values.policy_q_value(values.optimal_policy, s[:1], np.array([[1.0, 0.0]]), tail_tol=1e-4)
    np.testing.assert_allclose(q, 1.0 + 0.99 * (np.exp(-0.5) + 0.99 * 100.0), atol=1e-4)


def test_a_policy_bonus_is_added_to_every_steps_reward():
    """(actions, bonus) policies give the soft value: standing still with bonus b, V = (R + b) / (1 - gamma)."""
    s = np.array([[4.0, 8.0], [0.0, 0.0]])
    v = values.policy_value(lambda obs: (np.zeros_like(obs), np.full(len(obs), 0.2)), s, tail_tol=1e-5)
    np.testing.assert_allclose(v, (core.reward(s) + 0.2) / (1 - 0.99), atol=1e-4)


def test_stochastic_policy_value_averages_samples():
    """A policy that stays with prob. 1/2 and otherwise jumps away forever: V = R(g)/(1 - gamma/2) exactly
    when jumping away lands where reward is ~0 (far from g)."""
    rng = np.random.default_rng(0)
    g = np.array([[4.0, 8.0]])

    def policy(obs):
        far = np.abs(obs - DEFAULT_PARAMS.goal_array).max(axis=1, keepdims=True) > 0.5
        jump = rng.random((len(obs), 1)) < 0.5
        return np.where(far, 1.0, np.where(jump, 1.0, 0.0)) * np.ones_like(obs)

    v = values.policy_value(policy, g, samples=20_000, tail_tol=1e-4)
    # from g: stay a geometric number of steps; once it jumps it runs off at speed 1 per axis
    away = sum(0.99 ** t * np.exp(-0.5 * 2 * t * t) for t in range(1, 60))
    exact = (1.0 + 0.5 * 0.99 * away) / (1 - 0.5 * 0.99)
    assert abs(v[0] - exact) < 0.05


def test_reference_returns_and_normalized_score():
    est = values.estimate_reference_returns(num=200_000, seed=123)
    (opt, opt_se), (rnd, rnd_se) = est["optimal"], est["random"]
    assert abs(opt - values.OPTIMAL_RETURN) < 5 * opt_se + 5e-4
    assert abs(rnd - values.RANDOM_RETURN) < 5 * rnd_se + 5e-4
    np.testing.assert_allclose(values.normalized_score([values.OPTIMAL_RETURN, values.RANDOM_RETURN]), [100, 0])
    with pytest.raises(ValueError, match="default GridWorldParams"):
        values.normalized_score([1.0], GridWorldParams(goal=(0.0, 0.0)))


def test_reference_returns_match_a_loop_written_apart_from_the_package():
    """OPTIMAL_RETURN and RANDOM_RETURN recomputed without eor's code: the greedy policy s += clip(g - s, -1, 1)
    over a midpoint grid of mu0 = U([-2, 2]^2) (a smooth integrand: the grid mean is the integral to ~1e-4), and
    uniform random actions by Monte Carlo; reward exp(-0.5 |s - g|^2) at the state the action is taken in, H = 30."""
    goal, horizon = np.array([4.0, 8.0]), 30
    mid = -2 + 4 * (np.arange(400) + 0.5) / 400
    s = np.stack(np.meshgrid(mid, mid), -1).reshape(-1, 2)
    ret = np.zeros(len(s))
    for _ in range(horizon):
        ret += np.exp(-0.5 * ((s - goal) ** 2).sum(1))
        s = s + np.clip(goal - s, -1, 1)
    assert abs(ret.mean() - values.OPTIMAL_RETURN) < 1e-3
    rng = np.random.default_rng(2024)
    s, ret = rng.uniform(-2, 2, (200_000, 2)), np.zeros(200_000)
    for _ in range(horizon):
        ret += np.exp(-0.5 * ((s - goal) ** 2).sum(1))
        s = s + rng.uniform(-1, 1, s.shape)
    assert abs(ret.mean() - values.RANDOM_RETURN) < 5 * ret.std() / np.sqrt(len(ret)) + 5e-4


def test_params_are_validated():
    with pytest.raises(ValueError, match="max_step"):
        GridWorldParams(max_step=0.0)
    with pytest.raises(ValueError, match="start_low"):
        GridWorldParams(start_low=(1.0, 1.0), start_high=(0.0, 0.0))
    with pytest.raises(ValueError, match="k must be >= 1"):
        core.edge_of_reach(np.zeros((1, 2)), 0)
    for bad in (True, "30", 30.5, 0):  # True would be a 1-step episode, "30" a string that reads as 30
        with pytest.raises(ValueError, match="horizon must be"):
            GridWorldParams(horizon=bad)
    for bad in (0, -1, 2.0):
        with pytest.raises(ValueError, match="samples must be"):
            values.policy_value(values.optimal_policy, np.zeros((3, 2)), samples=bad)


@pytest.mark.parametrize("bad, message", [
    (lambda s: s[:, :1], r"shape \[3, 2\], got \(3, 1\)"), (lambda s: np.full(s.shape, np.nan), "finite"),
    (lambda s: s > 0, "real numbers, got dtype bool"),
])
def test_values_check_the_policys_actions(bad, message):
    from eor_envs.gridworld.values import policy_value, undiscounted_return

    for value in (policy_value, undiscounted_return):
        with pytest.raises(ValueError, match=f"the policy returned bad actions: actions must .*{message}"):
            value(bad, np.zeros((3, 2)))
