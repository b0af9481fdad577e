"""evaluate() on MuJoCo: the dataset's eval env (Hopper-v5), its Minari reference scores, per-episode
seeds (equal to a plain single-env run), and results independent of the number of parallel envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from eor_envs.evaluation import EPISODE_SEED_STRIDE, dataset_reference_scores, evaluate

HOPPER_REF = (-20.0, 3000.0)  # what the hopper_dataset fixture (conftest.py) stores


def _policy(obs):
    """A deterministic policy that falls quickly (short episodes keep the test fast)."""
    return np.tanh(np.stack([obs[:, 1], -obs[:, 2], obs[:, 5]], axis=1) * 3.0)


def _single_env_returns(seed: int, episodes: int) -> np.ndarray:
    env = gym.make("Hopper-v5")
    out = []
    for j in range(episodes):
        obs, _ = env.reset(seed=seed * EPISODE_SEED_STRIDE + j)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(_policy(obs[None])[0])
            total, done = total + r, term or trunc
        out.append(total)
    return np.array(out)


def test_hopper_evaluation_uses_dataset_reference_scores(hopper_dataset):
    assert dataset_reference_scores(hopper_dataset) == HOPPER_REF
    r = evaluate(_policy, dataset_id=hopper_dataset, episodes=3, seeds=[0, 1])
    assert r.env_id == "Hopper-v5" and r.reference_scores == HOPPER_REF
    lo, hi = HOPPER_REF
    np.testing.assert_allclose(r.normalized_scores, 100 * (r.returns - lo) / (hi - lo))
    assert len(np.unique(r.returns)) == r.returns.size  # episodes differ, so the next check has teeth
    np.testing.assert_allclose(r.returns[1], _single_env_returns(1, 3))  # exact per-episode seeds


def test_hopper_results_do_not_depend_on_num_envs(hopper_dataset):
    a = evaluate(_policy, "Hopper-v5", hopper_dataset, episodes=3, seeds=[5], num_envs=3)
    b = evaluate(_policy, "Hopper-v5", hopper_dataset, episodes=3, seeds=[5], num_envs=2)
    np.testing.assert_array_equal(a.returns, b.returns)


def test_mujoco_without_dataset_gives_raw_returns_only():
    r = evaluate(_policy, "Hopper-v5", episodes=2)
    assert r.normalized_scores is None and r.reference_scores is None and np.isfinite(r.returns).all()


def test_an_unbuilt_dataset_is_scored_with_the_shipped_reference_scores(monkeypatch):
    """Scoring a policy needs no dataset: the task's shipped reference scores are the ones its builds store."""
    from eor_envs.data import reference

    walker = lambda obs: np.zeros((len(obs), 6))  # noqa: E731
    r = evaluate(walker, dataset_id="eor/walker2d/medium-v0", episodes=1)
    assert r.reference_scores == reference.reference_scores("eor/walker2d/medium-v0")
    np.testing.assert_allclose(r.normalized_scores, 100 * (r.returns - r.reference_scores[0])
                               / (r.reference_scores[1] - r.reference_scores[0]))

    def no_selection(task):
        raise FileNotFoundError(f"no selection for {task}")

    monkeypatch.setattr(reference, "load_selection", no_selection)  # neither a build nor shipped scores: refused
    with pytest.raises(ValueError, match=r"cannot read the reference scores .* `eor datasets build "
                                         r"eor/walker2d/medium-v0`.*no shipped reference scores either"):
        evaluate(walker, dataset_id="eor/walker2d/medium-v0", episodes=1)


def test_dataset_and_env_must_agree(hopper_dataset):
    with pytest.raises(ValueError, match="evaluated on 'Hopper-v5', not 'Walker2d-v5'"):
        evaluate(_policy, "Walker2d-v5", hopper_dataset, episodes=1)


def test_too_many_separate_mujoco_envs_are_refused_before_any_is_built(monkeypatch):
    """num_envs defaults to episodes: 100,000 Hopper episodes would build 100,000 simulators at once."""
    built = []
    monkeypatch.setattr(gym, "make_vec", lambda *a, **k: built.append(a) or pytest.fail("built the envs"))
    with pytest.raises(ValueError, match=r"num_envs=1001 .* num_envs <= 1000"):
        evaluate(_policy, "Hopper-v5", episodes=1001)
    assert not built
