"""`eor train`: every offline algorithm runs end to end on a tiny dataset (and the tiny model),
through the registered envs, writes a policy `eor evaluate` scores, and refuses bad settings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.offline import ALGOS, TABLE5, OfflineSpec, final_scores, train_offline
from eor_envs.evaluation import evaluate

from .conftest import DATASET_ID, TINY_RUN
from .conftest import metric_rows as _rows
from .conftest import tiny_offline_spec as _spec


@pytest.mark.parametrize("algo", ALGOS)
def test_every_algorithm_trains_and_writes_an_evaluable_policy(algo, dataset, tiny_model, tmp_path):
    run = train_offline(_spec(algo, tiny_model), tmp_path)
    scores = final_scores(run)
    assert len(scores) == 2 and np.isfinite(scores).all()
    res = evaluate(str(run / "policy.pt"), dataset_id=DATASET_ID, episodes=2, seeds=(0,))
    assert np.isfinite(res.normalized_scores).all()
    meta = json.loads((run / "spec.json").read_text())
    assert meta["hyperparameters"]["dynamics"] == {"oracle": "true", "ravl": "model", "mopo": "model",
                                                   "mbpo": "model"}.get(algo, "none")


def test_defaults_follow_the_papers_tables():
    hp = OfflineSpec("ravl", "eor/hopper/medium-v0").hyperparameters()
    assert (hp["num_critics"], hp["eta"], hp["rollout_length"], hp["real_ratio"]) == TABLE5[("hopper", "medium")]
    assert OfflineSpec("ravl", "eor/walker2d/mixed-v0", eta=3.0).hyperparameters()["eta"] == 3.0
    mopo = OfflineSpec("mopo", "eor/hopper/medium-v0").hyperparameters()
    assert (mopo["penalty"], mopo["num_critics"], mopo["dynamics"]) == ("mopo", 2, "model")
    assert OfflineSpec("oracle", "eor/hopper/medium-v0").hyperparameters()["dynamics"] == "true"
    assert OfflineSpec("bc", "eor/hopper/medium-v0").hyperparameters()["real_ratio"] == 1.0


@pytest.mark.parametrize("kw, match", [
    ({"algo": "cql"}, "unknown algorithm 'cql'"),
    ({"dataset_id": "eor/hopper/bogus-v0"}, "unknown eor dataset id"),
    ({"dataset_id": "eor/gridworld/random-v0"}, "grid world"),
    ({"algo": "bc", "rollout_length": 3}, "model-free"),
    ({"algo": "ravl", "penalty_coef": 1.0}, "mopo only"),
    ({"algo": "oracle", "model_path": "m.pt"}, "learned-model"),
    ({"algo": "bc", "num_critics": 3}, "no critics"),
    ({"algo": "bc", "manual_grad": True}, "no critics.*manual_grad"),
    ({"algo": "bc", "corl": True}, "no critics.*corl"),
    ({"epochs": 0}, "epochs"),
    ({"probe_starts": -1}, "probe_starts"),
    ({"probe_horizon": 0}, "probe_horizon"),
    ({"real_ratio": 1.5}, r"real_ratio must be in \[0, 1\]"),
    ({"eta": float("nan")}, "eta must be a finite number"),
    ({"algo": "bc", "num_rollouts": 10}, "model-free.*num_rollouts"),
    ({"algo": "mbpo", "rollout_length": 500}, r"probe's horizon \(500\) must exceed the rollout length \(500\)"),
    ({"algo": "sac-n", "eta": 1.0}, "sac-n has no diversity term .* makes it EDAC: use edac"),
    ({"algo": "edac", "eta": 0.0}, "edac with eta 0 has no diversity term, which makes it SAC-N: use sac-n"),
    ({"seed": 2**31 - 1}, r"seed must be an integer in \[0, 2146483647\] \(evaluate's seeds\), got 2147483647"),
    ({"seed": -1}, "seed must be an integer"),
    ({"seed": True}, "seed must be an integer"),
    ({"eval_episodes": 1001}, r"eval_episodes must be <= 1000 \(one evaluation env each\), got 1001"),
    ({"algo": "ravl", "num_critics": 1}, r"ravl's diversity term \(eta 100\) needs num_critics >= 2, got 1"),
])
def test_bad_settings_are_refused_with_the_reason(kw, match):
    with pytest.raises(ValueError, match=match):
        OfflineSpec(**{"algo": "mopo", "dataset_id": "eor/hopper/medium-v0", **kw})


def test_unbuilt_dataset_names_the_build_command(tmp_path):
    with pytest.raises(FileNotFoundError, match="eor datasets build"):
        train_offline(OfflineSpec("bc", "eor/walker2d/medium-v0", **TINY_RUN), tmp_path)


def test_run_names_tag_what_differs_from_the_defaults():
    assert OfflineSpec("bc", "eor/hopper/medium-v0", seed=2).run_name == "bc_hopper-medium-v0_s2"
    name = OfflineSpec("mopo", "eor/hopper/medium-v0", penalty_coef=5.0, rollout_length=1, epochs=9).run_name
    assert name == "mopo_hopper-medium-v0_s0_k1_lam5.0"
    fast = OfflineSpec("edac", "eor/hopper/medium-v0", manual_grad=True)
    assert fast.run_name == "edac_hopper-medium-v0_s0_mg"
    from agents.offline import _agent
    assert _agent(fast, fast.hyperparameters(), 11, 3, "cpu").config.manual_critic_grad
    corl = OfflineSpec("ravl", "eor/hopper/medium-v0", corl=True)
    assert corl.run_name == "ravl_hopper-medium-v0_s0_corl"
    assert _agent(corl, corl.hyperparameters(), 11, 3, "cpu").config.update_order == "alpha-first"


def test_a_setting_given_at_its_default_is_the_default_run():
    explicit = OfflineSpec("mopo", "eor/hopper/medium-v0", rollout_length=5, real_ratio=0.05, penalty_coef=1.0)
    assert explicit == OfflineSpec("mopo", "eor/hopper/medium-v0")
    assert explicit.run_name == "mopo_hopper-medium-v0_s0"
    table5 = OfflineSpec("ravl", "eor/hopper/medium-v0", num_critics=50, eta=100.0, rollout_length=1, real_ratio=0.5)
    assert table5.run_name == "ravl_hopper-medium-v0_s0"


def test_cli_trains_and_reports_or_names_the_problem(dataset, tmp_path, capsys):
    from eor_envs.cli import main

    rc = main(["train", "bc", "--dataset", DATASET_ID, "--epochs", "1", "--updates", "3", "--eval-episodes", "2",
               "--seeds", "0", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "final normalized score" in out
    runs = [f"--policy {tmp_path}/bc_hopper-random-v0_s{s}_G3/policy.pt" for s in (0, 1)]
    assert " ".join(runs) in out
    assert main(["train", "bc", "--dataset", DATASET_ID, "--k", "2", "--out", str(tmp_path)]) == 2
    assert "model-free" in capsys.readouterr().err
    assert main(["train", "bc", "--dataset", DATASET_ID, "--manual-grad", "--out", str(tmp_path)]) == 2
    assert "manual_grad and corl do not apply" in capsys.readouterr().err


def test_true_values_discount_exactly():
    import gymnasium as gym

    from agents.offline_probe import GAMMA, true_values

    env = gym.make_vec("eor/GridWorldRollout-v0", num_envs=5, rollout_length=40)
    v = true_values(lambda o: np.zeros((len(o), 2), np.float32), env, seed=3, horizon=40, at_step=15)
    reward = np.exp(-0.5 * ((v["obs0"] - np.array([4.0, 8.0])) ** 2).sum(1))  # standing still: the start's reward
    np.testing.assert_allclose(v["v0"], reward * (1 - GAMMA ** 40) / (1 - GAMMA), rtol=1e-12)
    np.testing.assert_allclose(v["v_k"], reward * (1 - GAMMA ** 25) / (1 - GAMMA), rtol=1e-12)
    np.testing.assert_array_equal(v["obs_k"], v["obs0"])
    assert (v["steps"] == 40).all() and v["alive_k"].all()


def test_true_values_at_step_k_follow_the_rollout_and_its_terminations():
    from agents.offline_probe import true_values

    class Walk:  # a 1-d walk: obs = t, reward 1 per step, rollout i terminates after i + 1 steps
        def reset(self, seed, options=None):
            self.t = np.zeros(4)
            return self.t[:, None].copy(), {}

        def step(self, action):
            self.t += 1
            return self.t[:, None].copy(), np.ones(4), self.t >= np.arange(4) + 1, np.zeros(4, bool), {}

    v = true_values(lambda o: np.zeros((len(o), 1)), Walk(), seed=0, horizon=10, at_step=2)
    assert v["steps"].tolist() == [1, 2, 3, 4]
    assert v["alive_k"].tolist() == [False, False, True, True] and (v["obs_k"][2:, 0] == 2).all()
    np.testing.assert_allclose(v["v_k"][2:], [1.0, 1 + 0.99])  # rewards from step 2 on: 1 and 2 steps left


def test_probe_compares_the_critic_with_true_values(dataset, tiny_model, tmp_path):
    from agents.offline_probe import format_probe, probe_run

    run = train_offline(_spec("oracle", tiny_model), tmp_path)
    p = probe_run(run, starts=8, horizon=20)
    assert p["epoch"] == 2 and p["starts"] == 8
    assert np.isfinite([p["q_estimate_mean"], p["true_value_mean"], p["q_error_mean"]]).all()
    assert p["q_error_mean"] == pytest.approx(p["q_estimate_mean"] - p["true_value_mean"])
    assert "critic min-Q" in format_probe(p)
    assert p["rollout_length"] == 5 and 0 <= p["alive_at_k"] <= 1  # the oracle's k: rollout-end states too
    assert "steps on (where the run's rollouts end" in format_probe(p)
    assert 0 < p["edge_share_buffer"] <= 0.2 and p["diag_edge_states"] == 8  # k = 5: at most 1 in 5 transitions
    assert np.isfinite([p["q_err_edge"], p["q_err_other"], p["var_edge"], p["var_other"]]).all()
    assert "edge-of-reach state, one never trained on" in format_probe(p)
    with pytest.raises(ValueError, match="no critic"):
        probe_run(train_offline(_spec("bc", tiny_model), tmp_path))


def test_probes_name_a_run_of_the_other_command_and_a_spec_that_is_not_one(tmp_path):
    from agents.gridworld_probe import load_run_agent
    from agents.offline_probe import probe_run

    run = tmp_path / "run"
    run.mkdir()
    (run / "spec.json").write_text("[]")
    for probe in (probe_run, load_run_agent):
        with pytest.raises(ValueError, match=r"spec.json holds a list, not a run's spec"):
            probe(run)
    (run / "spec.json").write_text(json.dumps({"agent": "sac", "k": 5}))  # a grid-world run's
    with pytest.raises(ValueError, match=r"not an `eor train` run.*`eor reproduce gridworld --probe` reads it"):
        probe_run(run)
    (run / "spec.json").write_text(json.dumps({"algo": "ravl", "dataset_id": DATASET_ID}))
    with pytest.raises(ValueError, match=r"is an `eor train` run of .*, not a grid-world run: `eor train --probe`"):
        load_run_agent(run)


def test_probe_cli_writes_json_only_when_every_run_was_probed(dataset, tiny_model, tmp_path, capsys):
    from eor_envs.cli import main

    run, out = train_offline(_spec("oracle", tiny_model), tmp_path), tmp_path / "probe.json"
    assert main(["train", "--probe", str(run), "--probe-starts", "8", "--json", str(out)]) == 0
    (p,) = json.loads(out.read_text())
    assert p["run"] == run.name and p["starts"] == 8 and np.isfinite(p["q_err_edge_se"])
    assert "critic min-Q" in capsys.readouterr().out
    out.unlink()
    assert main(["train", "--probe", str(run), str(tmp_path / "nothing"), "--json", str(out)]) == 2
    assert not out.exists() and not list(tmp_path.glob(".probe.json*"))


def test_the_probe_while_training_logs_the_final_probe_and_changes_nothing(dataset, tiny_model, tmp_path):
    from agents.offline_probe import probe_run

    probed = train_offline(_spec("oracle", tiny_model, probe_starts=8, probe_horizon=20), tmp_path / "a")
    plain = train_offline(_spec("oracle", tiny_model, probe_starts=0), tmp_path / "b")
    probe_cols = ("probe_q", "probe_true", "probe_steps", "probe_q_k", "probe_true_k", "probe_alive_k",
                  "edge_share_buffer", "q_err_edge", "q_err_other", "q_true_edge", "q_true_other", "var_edge",
                  "var_other", "diag_edge_states")
    rows = _rows(probed)
    assert [{k: v for k, v in r.items() if k not in probe_cols} for r in rows] == _rows(plain)
    assert all(c not in _rows(plain)[0] for c in probe_cols)
    last = probe_run(probed, starts=8, horizon=20)  # the checkpoint holds the final epoch's agent
    assert float(rows[-1]["probe_q"]) == pytest.approx(last["q_estimate_mean"])
    assert float(rows[-1]["probe_true"]) == pytest.approx(last["true_value_mean"])
    assert float(rows[-1]["probe_q_k"]) == pytest.approx(last["q_estimate_k_mean"], nan_ok=True)
    for col in ("edge_share_buffer", "q_err_edge", "q_err_other", "var_edge"):  # the buffer probe, too
        assert float(rows[-1][col]) == pytest.approx(last[col], nan_ok=True)
    assert float(rows[-1]["edge_share_buffer"]) > 0 and np.isfinite(float(rows[-1]["q_err_edge"]))
    # a run made before the probe existed (its spec.json has no probe fields) is still continued
    meta = json.loads((probed / "spec.json").read_text())
    (probed / "spec.json").write_text(json.dumps({k: v for k, v in meta.items() if not k.startswith("probe")}))
    train_offline(_spec("oracle", tiny_model, epochs=3, probe_starts=8, probe_horizon=20), tmp_path / "a")
    assert len(_rows(probed)) == 3


def test_plot_draws_runs_side_by_side_and_names_a_non_run(dataset, tiny_model, tmp_path, capsys):
    from eor_envs.cli import main

    runs = [train_offline(_spec(a, tiny_model), tmp_path) for a in ("oracle", "bc")]
    fig = tmp_path / "cmp.png"
    assert main(["train", "--plot", *map(str, runs), "--figure", str(fig)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(tmp_path.glob(".cmp.png.*"))
    out = capsys.readouterr().out  # each run's evaluated epochs as a table; the oracle's with its probes
    assert "| epoch | score | mean Q (buffer) | alpha | critic (data) | true (data) | critic (k on)" in out
    assert "| error (buffer edge) | error (buffer other) | variance (edge) | variance (other) |" in out
    assert out.count("\n| 2 | ") == 2 and "bc_" in out
    rows = [r for r in _rows(runs[0]) if r["q_err_edge"] not in ("", "nan")]  # the oracle's probes, counted
    err = sum(float(r["q_err_edge"]) > float(r["q_err_other"]) for r in rows)
    var = sum(float(r["var_edge"]) > float(r["var_other"]) for r in rows)
    assert rows and f"the error at {err} of {len(rows)} probes, the ensemble variance at {var} of {len(rows)}." in out
    assert out.count("Higher at the buffer's edge-of-reach") == 1  # BC has no buffer probe
    assert main(["train", "--plot", str(tmp_path / "nothing"), "--figure", str(tmp_path / "x.png")]) == 2
    assert "not an `eor train` run directory" in capsys.readouterr().err and not (tmp_path / "x.png").exists()


def test_error_ratio_ranks_only_overestimates():
    from agents.offline_plots import overestimate_ratio

    edge, other = np.array([-5.7, 0.8, 88.9, 10.0, np.nan]), np.array([-2.0, -6.1, 81.9, 0.0, 3.0])
    ratio = overestimate_ratio(edge, other)  # the first two pairs are real epoch-5 probes (Oracle s0, MBPO s1)
    assert np.isnan(ratio[[0, 1, 3, 4]]).all() and ratio[2] == pytest.approx(88.9 / 81.9)


def _oracle_rollouts(num: int, k: int, seed: int = 0) -> tuple[dict, np.ndarray]:
    """Random-action k-step oracle rollouts from the dataset as buffer arrays, and each transition's step."""
    import gymnasium as gym

    env = gym.make_vec("eor/HopperOracle-v0", num_envs=num, dataset_id=DATASET_ID, rollout_length=k)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    running, parts = np.ones(num, dtype=bool), []
    while running.any():
        nxt, rew, term, trunc, info = env.step(rng.uniform(-1, 1, (num, 3)))
        parts.append((obs[running], nxt[running], term[running], info["rollout_step"][running]))
        running &= ~(term | trunc)
        obs = nxt
    env.close()
    arrays = {"obs": np.concatenate([p[0] for p in parts]).astype(np.float32),
              "next_obs": np.concatenate([p[1] for p in parts]).astype(np.float32),
              "done": np.concatenate([p[2] for p in parts]).astype(np.float32)}
    return arrays, np.concatenate([p[3] for p in parts])


def test_the_buffers_edge_of_reach_states_are_the_last_states_of_full_rollouts(dataset):
    from agents.offline_probe import rollout_end_mask

    arrays, step = _oracle_rollouts(200, k=5)
    done = arrays["done"] == 1
    assert done.any() and (step < 5).any()  # some rollouts end early: their last states are not edge-of-reach
    np.testing.assert_array_equal(rollout_end_mask(arrays), (step == 5) & ~done)
    shuffled = {key: v[::-1].copy() for key, v in arrays.items()}  # the buffer's order does not matter
    np.testing.assert_array_equal(rollout_end_mask(shuffled), ((step == 5) & ~done)[::-1])


def test_the_buffer_probe_rolls_the_truth_out_from_the_buffers_own_states(dataset, tiny_model, tmp_path):
    from agents.common.checkpoint import load_checkpoint
    from agents.offline_probe import probe_buffer, true_values
    from agents.sac import SAC, SACConfig
    from eor_envs.mujoco.tasks import get_task

    run = train_offline(_spec("oracle", tiny_model), tmp_path)
    state = load_checkpoint(run / "checkpoint.pt")["mbpo"]
    agent = SAC(SACConfig(**state["agent"]["config"]), seed=0)
    agent.load_state_dict(state["agent"])
    arrays, step = _oracle_rollouts(20, k=3, seed=1)
    p = probe_buffer(agent, arrays, DATASET_ID, num_states=1000, horizon=15, seed=0)
    alive = arrays["done"] == 0
    edge, other = (step == 3) & alive, (step < 3) & alive
    assert p["diag_edge_states"] == edge.sum() and p["edge_share_buffer"] == pytest.approx(edge.mean())
    # the same true values from the same states, put into the simulator by hand (float64 obs -> state)
    import gymnasium as gym

    env = gym.make_vec("eor/HopperOracle-v0", num_envs=int(edge.sum()), dataset_id=DATASET_ID, rollout_length=15)
    qpos, qvel = get_task("hopper").state_from_obs(arrays["next_obs"][edge].astype(np.float64))
    truth = true_values(lambda o: agent.act(o, deterministic=True), env, 0, 15, options={"qpos": qpos, "qvel": qvel})
    env.close()
    assert p["q_true_edge"] == pytest.approx(truth["v0"].mean(), rel=1e-9)
    q = agent.q_values(arrays["next_obs"][edge], agent.act(arrays["next_obs"][edge], deterministic=True))
    assert p["q_err_edge"] == pytest.approx((q.min(0) - truth["v0"]).mean(), rel=1e-6)
    assert p["var_edge"] == pytest.approx(q.var(0).mean(), rel=1e-5)
    assert p["q_true_other"] > 0 and other.sum() >= 1
