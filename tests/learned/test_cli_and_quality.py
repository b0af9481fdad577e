"""`eor model train|eval` and the model-quality report against the oracle."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eor_envs.cli import main
from eor_envs.learned.datasets import load_transitions, transitions_checksum
from eor_envs.learned.env import make_model_vector_env
from eor_envs.learned.model_file import load_model
from eor_envs.learned.quality import _dataset_action_starts, evaluate_model

from .conftest import DATASET_ID


def test_train_command_saves_a_model_recording_its_dataset(dataset, tmp_path, capsys):
    out = tmp_path / "m.pt"
    rc = main(["model", "train", "--dataset", dataset, "--out", str(out), "--max-epochs", "2",
               "--hidden", "16", "16", "--batch-size", "128", "--no-progress", "--half"])
    assert rc == 0 and out.exists() and not (tmp_path / "m.pt.ckpt").exists()
    saved = load_model(out)
    assert saved.dataset_id == DATASET_ID
    assert saved.dataset_checksum == transitions_checksum(load_transitions(dataset))
    assert saved.info["epochs"] == 2 and saved.info["stopped_by"] == "max epochs"
    assert len(saved.info["elites"]) == 5
    assert saved.model.config.hidden == (16, 16)
    assert "saved" in capsys.readouterr().out


def test_eval_command_prints_the_report(dataset, tiny_model, tmp_path, capsys):
    js = tmp_path / "r.json"
    rc = main(["model", "eval", "--model", str(tiny_model), "--starts", "20", "--horizons", "1", "3",
               "--json", str(js)])
    out = capsys.readouterr().out
    assert rc == 0 and "per-step reward: model" in out and "horizon" in out
    report = json.loads(js.read_text())
    assert set(report["horizon_error"]) == {"1", "3"}


def test_one_step_error_is_the_distance_to_the_dataset_next_state(dataset, tiny_model):
    # With the dataset's own actions the oracle reproduces the dataset's next states (to ~1e-12), so
    # the horizon-1 error of the deterministic model is |mean prediction - next_obs| directly.
    report = evaluate_model(tiny_model, num_starts=40, horizons=(1,), deterministic=True, seed=2)
    tr = load_transitions(dataset)
    idx = np.asarray(report.start_indices)
    env = make_model_vector_env(40, model_path=tiny_model)
    means, _ = env.dynamics.predict(tr["observations"][idx], tr["actions"][idx])
    pred = means[env.dynamics.elites].mean(dim=0).numpy()[:, :-1]
    err = np.linalg.norm(pred - tr["next_observations"][idx], axis=1)
    assert report.horizon_error[1]["mean"] == pytest.approx(err.mean(), rel=1e-5)
    assert report.reward_true[0] == pytest.approx(tr["rewards"][idx].mean(), rel=1e-9)


def test_dataset_action_starts_stay_inside_episodes():
    obs = np.arange(10, dtype=float)[:, None]
    nxt = obs + 1
    nxt[4] = 99  # an episode boundary after transition 4
    ends = np.zeros(10, dtype=bool)
    tr = {"observations": obs, "next_observations": nxt, "terminals": ends, "timeouts": ends}
    assert _dataset_action_starts(tr, 3).tolist() == [0, 1, 2, 5, 6, 7]
    with pytest.raises(ValueError, match="actions must be"):
        evaluate_model("unused.pt", actions="bogus")
    with pytest.raises(ValueError, match="only used with actions='policy'"):
        evaluate_model("unused.pt", policy_path="actor.pt")


def test_policy_actions_run_the_actor_closed_loop_in_both_envs(dataset, tiny_model):
    # Step 1 starts from the same states, so both envs get the same actor action there: the horizon-1
    # error is |model mean(s, pi(s)) - oracle step(s, pi(s))| of the shipped hopper expert.
    from eor_envs.data.policies import ActorPolicy
    from eor_envs.data.reference import load_selection, policies_dir
    from eor_envs.mujoco.oracle import make_oracle_vector_env

    report = evaluate_model(tiny_model, num_starts=30, horizons=(1, 3), deterministic=True, seed=1,
                            actions="policy")
    assert report.actions.startswith("policy ") and "actor_" in report.actions
    tr = load_transitions(dataset)
    idx = np.asarray(report.start_indices)
    pi = ActorPolicy(policies_dir("hopper") / load_selection("hopper")["expert"]["file"], stochastic=False)
    act = pi.sample(tr["observations"][idx], [])
    env = make_model_vector_env(30, model_path=tiny_model)
    means, _ = env.dynamics.predict(tr["observations"][idx], act)
    pred = means[env.dynamics.elites].mean(dim=0).numpy()[:, :-1]
    oracle = make_oracle_vector_env(30, task="hopper", rollout_length=1, num_threads=1)
    oracle.reset(seed=0, options={"qpos": tr["qpos"][idx], "qvel": tr["qvel"][idx]})
    true_next = oracle.step(act)[0]
    oracle.close()
    err = np.linalg.norm(pred - true_next, axis=1)
    assert report.horizon_error[1]["mean"] == pytest.approx(err.mean(), rel=1e-5)
    assert report.horizon_error[3]["count"] <= 30


def test_closed_loop_feeds_each_env_its_own_states_beyond_step_1(dataset, tiny_model, monkeypatch):
    # Horizon 1 cannot tell closed from open loop (both envs start from the same states). A recording actor
    # shows what the policy saw at steps 2 and 3: the model env's input is the model's own prediction, the
    # oracle env's input is the true simulator's state after the oracle's own actions (replayed here in
    # fresh envs), and the horizon-h error is the distance between the two envs' states after step h (the
    # inputs of step h + 1) where neither env ended before.
    import eor_envs.learned.quality as quality
    from eor_envs.mujoco.oracle import make_oracle_vector_env

    real = quality._load_policy("hopper", None, 11)
    seen = []  # (observations, actions), alternating model env, oracle env, per step

    class Recording:
        path = "recording"

        def sample(self, obs, _):
            act = real.sample(obs, [])
            seen.append((np.array(obs), np.array(act)))
            return act

    monkeypatch.setattr(quality, "_load_policy", lambda *a: Recording())
    report = evaluate_model(tiny_model, num_starts=20, horizons=(1, 2, 3), deterministic=True, seed=3,
                            actions="policy")
    assert len(seen) == 6
    (m1, _), (o1, _) = seen[0], seen[1]
    np.testing.assert_array_equal(m1, o1)  # step 1: the same start states
    m2, o2 = seen[2][0], seen[3][0]
    assert np.abs(m2 - o2).max() > 1e-3  # step 2: the model's states, not the oracle's
    idx = np.asarray(report.start_indices)
    tr = load_transitions(dataset)
    oracle = make_oracle_vector_env(20, task="hopper", rollout_length=3, num_threads=1)
    oracle.reset(seed=0, options={"qpos": tr["qpos"][idx], "qvel": tr["qvel"][idx]})
    o_next, _, term, _, _ = oracle.step(seen[1][1])
    np.testing.assert_allclose(o_next, o2, atol=1e-9)
    o_next2 = oracle.step(seen[3][1])[0]
    oracle.close()
    np.testing.assert_allclose(o_next2, seen[5][0], atol=1e-9)  # step 3 too
    model = make_model_vector_env(20, model_path=tiny_model, rollout_length=3, deterministic=True)
    model.reset(seed=0, options={"observations": m1})
    m_next, _, m_term, _, _ = model.step(seen[0][1])
    np.testing.assert_allclose(m_next, m2, atol=1e-6)
    both = ~term & ~m_term  # the rollouts neither env ended at step 1
    assert report.horizon_error[1]["mean"] == pytest.approx(np.linalg.norm(m2 - o2, axis=1).mean(), rel=1e-6)
    assert report.horizon_error[2]["count"] == both.sum() >= 15
    err = np.linalg.norm(seen[4][0] - seen[5][0], axis=1)[both]  # the states after step 2
    assert report.horizon_error[2]["mean"] == pytest.approx(err.mean(), rel=1e-6)


def test_commands_report_bad_input_with_exit_code_2(dataset, tiny_model, tmp_path, capsys):
    assert main(["model", "eval", "--model", str(tmp_path / "missing.pt")]) == 2
    assert "no learned model" in capsys.readouterr().err
    assert main(["model", "eval", "--model", str(tiny_model), "--dataset", "eor/hopper/medium-v0"]) == 2
    assert "trained on dataset" in capsys.readouterr().err
    assert main(["model", "train", "--dataset", "eor/nope/x-v0", "--out", str(tmp_path / "m.pt")]) == 2
