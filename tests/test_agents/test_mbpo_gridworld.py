"""agents.mbpo / oracle_patch / gridworld: the loop, the buffer it fills, the exact oracle patch,
reproducibility, and save-stop-resume equality."""

from __future__ import annotations

import csv
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import eor_envs  # noqa: F401
from agents.common.provenance import code_version
from agents.gridworld import GridRunSpec, run_gridworld
from agents.mbpo import MBPO, MBPOConfig
from agents.oracle_patch import OraclePatch
from agents.sac import SAC, SACConfig
from eor_envs.gridworld.core import DEFAULT_PARAMS, edge_of_reach
from eor_envs.gridworld.values import policy_q_value, policy_value

TINY = {"hidden": 16, "layers": 2, "num_rollouts": 64, "updates_per_epoch": 10, "diag_every": 1,
        "checkpoint_every": 1}


def _trainer(k=5, n=64, updates=5, hook=None, seed=0, epochs=2):
    env = gym.make_vec("eor/GridWorldRolloutK5-v0" if k == 5 else "eor/GridWorldRollout-v0", num_envs=n,
                       vectorization_mode="vector_entry_point")
    agent = SAC(SACConfig(obs_dim=2, act_dim=2, hidden=16, layers=2, batch_size=32), seed=seed)
    cfg = MBPOConfig(epochs=epochs, num_rollouts=n, updates_per_epoch=updates, buffer_retain_epochs=2)
    return MBPO(agent, env, cfg, seed=seed, patch_hook=hook, batch_size=32)


def test_collect_fills_k_steps_per_rollout_with_exact_edge_flags():
    tr = _trainer(k=5)
    stats = tr.collect()
    arr = tr.buffer.arrays()
    assert stats["rollout_transitions"] == 64 * 5 == len(arr["obs"])
    np.testing.assert_array_equal(arr["edge"], edge_of_reach(arr["next_obs"].astype(np.float64), 5))
    np.testing.assert_allclose(arr["next_obs"], arr["obs"] + np.clip(arr["act"], -1, 1), atol=1e-5)
    assert tr.last_trajectories.shape == (32, 6, 2)


def test_buffer_retains_configured_epochs():
    tr = _trainer(k=5, updates=1, epochs=3)
    for _ in range(3):
        tr.train_epoch()
    assert len(tr.buffer) == 2 * 64 * 5


def test_mbpo_rejects_mismatched_env():
    env = gym.make_vec("eor/GridWorldRolloutK5-v0", num_envs=8, vectorization_mode="vector_entry_point")
    agent = SAC(SACConfig(obs_dim=2, act_dim=2, hidden=8, layers=1), seed=0)
    with pytest.raises(ValueError, match="num_envs"):
        MBPO(agent, env, MBPOConfig(num_rollouts=16))
    with pytest.raises(ValueError, match="real_ratio"):
        MBPOConfig(real_ratio=1.5)


def test_batches_have_the_agents_batch_size():
    env = gym.make_vec("eor/GridWorldRolloutK5-v0", num_envs=8, vectorization_mode="vector_entry_point")
    agent = SAC(SACConfig(obs_dim=2, act_dim=2, hidden=8, layers=1, batch_size=48), seed=0)
    trainer = MBPO(agent, env, MBPOConfig(num_rollouts=8, updates_per_epoch=1))
    trainer.collect()
    assert trainer.batch_size == 48 and len(trainer.sample_batch()["obs"]) == 48
    with pytest.raises(ValueError, match="batch_size=32 but the agent's config has batch_size=48"):
        MBPO(agent, env, MBPOConfig(num_rollouts=8), batch_size=32)
    for bad in (0, -1):
        with pytest.raises(ValueError, match="checkpoint_every"):
            MBPOConfig(checkpoint_every=bad)


class _ZeroPolicyAgent:
    """Stands still: V^pi(s) = sum_t gamma^t R(s), known without any learning."""

    def act(self, obs, deterministic=True):
        return np.zeros((len(obs), 2), dtype=np.float32)


def test_oracle_patch_patches_exactly_edge_of_reach_next_states():
    rng = np.random.default_rng(0)
    # Next states spread over and beyond the k=5 reach box, many in the edge band 6 < |s|_inf <= 7.
    nxt = rng.uniform(-8, 8, size=(2000, 2)).astype(np.float32)
    arrays = {"next_obs": nxt, "done": np.zeros(2000, np.float32), "patch_mask": np.zeros(2000, bool),
              "patch_value": np.full(2000, -1.0, np.float32)}
    arrays["done"][:10] = 1.0  # terminal transitions are never patched
    hook = OraclePatch(DEFAULT_PARAMS, rollout_length=5, tail_tol=0.01)
    stats = hook.refresh(arrays, _ZeroPolicyAgent())
    expected = edge_of_reach(nxt.astype(np.float64), 5) & (arrays["done"] == 0)
    assert 100 < expected.sum() < 2000
    np.testing.assert_array_equal(arrays["patch_mask"], expected)
    true = policy_value(_ZeroPolicyAgent().act, nxt[expected].astype(np.float64), tail_tol=0.01)
    np.testing.assert_allclose(arrays["patch_value"][expected], true, rtol=1e-5, atol=1e-5)
    assert np.all(arrays["patch_value"][~expected] == 0.0)
    assert stats["patched_states"] == expected.sum()


class _ZeroPolicyWithEntropy(_ZeroPolicyAgent):
    """Stands still with a constant log-density: the soft value adds -alpha * logp to every step's reward."""

    alpha, logp = 0.1, -1.5

    def sample_with_log_prob(self, obs):
        return np.zeros((len(obs), 2), np.float32), np.full(len(obs), self.logp, np.float32)


def test_soft_oracle_patch_adds_the_entropy_bonus_of_every_step():
    nxt = np.array([[6.5, 0.0], [0.0, -6.8], [6.9, 6.9]], np.float32)  # all in the k = 5 edge band
    def arrays():
        return {"next_obs": nxt, "done": np.zeros(3, np.float32), "patch_mask": np.zeros(3, bool),
                "patch_value": np.zeros(3, np.float32)}
    plain, soft = arrays(), arrays()
    OraclePatch(DEFAULT_PARAMS, rollout_length=5, tail_tol=1e-4).refresh(plain, _ZeroPolicyWithEntropy())
    OraclePatch(DEFAULT_PARAMS, rollout_length=5, tail_tol=1e-4, soft=True).refresh(soft, _ZeroPolicyWithEntropy())
    assert plain["patch_mask"].all() and soft["patch_mask"].all()
    bonus = -_ZeroPolicyWithEntropy.alpha * _ZeroPolicyWithEntropy.logp / (1 - 0.99)  # 15
    np.testing.assert_allclose(soft["patch_value"] - plain["patch_value"], bonus, atol=1e-3)


def test_the_soft_q_error_compares_the_critic_with_the_value_it_estimates():
    """The diagnostics' soft columns: Q_soft(s, a) = R(s) + gamma * (V^pi(s') + the entropy bonus of every step
    from s'), for a policy whose value is known; and computing them leaves training's noise stream alone."""
    from agents.gridworld_diagnostics import GridWorldDiagnostics

    class Agent(_ZeroPolicyWithEntropy):
        device = "cpu"

        def sample_with_log_prob(self, obs, generator=None):
            assert generator is not None  # the diagnostic's own, never the agent's
            return super().sample_with_log_prob(obs)

    diag = GridWorldDiagnostics(DEFAULT_PARAMS, 5, tail_tol=1e-3)
    s = np.array([[0.0, 0.0], [4.0, 8.0], [6.5, -3.0]])
    a = np.array([[1.0, 1.0], [0.0, 0.0], [-0.5, 0.2]])
    soft = diag.soft_q_value(Agent(), s, a, epoch=5, pool="other")
    plain = policy_q_value(_ZeroPolicyAgent().act, s, a, tail_tol=1e-4)
    bonus = 0.99 * -Agent.alpha * Agent.logp / (1 - 0.99)  # from s' on: gamma * 0.15 / (1 - gamma)
    np.testing.assert_allclose(soft - plain, bonus, atol=2e-3)

    tr = _trainer(k=5, n=64, updates=2)
    tr.collect()
    arrays = tr.buffer.arrays()
    edge = edge_of_reach(arrays["next_obs"].astype(np.float64), 5)
    before = tr.agent.generator.get_state().clone()
    res = diag.q_errors(tr.agent, arrays["next_obs"], edge, epoch=1)
    assert torch.equal(tr.agent.generator.get_state(), before)
    assert np.isfinite(res["q_err_soft_other"]) and np.isfinite(res["q_true_soft_other"])
    again = GridWorldDiagnostics(DEFAULT_PARAMS, 5, tail_tol=1e-3).q_errors(tr.agent, arrays["next_obs"], edge, epoch=1)
    np.testing.assert_equal(again, res)  # seeded per (seed, epoch, pool): a resumed run repeats these numbers


def test_oracle_patch_in_the_loop_marks_buffer_edge_transitions():
    hook = OraclePatch(DEFAULT_PARAMS, rollout_length=5, tail_tol=1.0)
    tr = _trainer(k=5, n=256, updates=2, hook=hook)
    # Push the policy to the edge: a policy that always moves (+1, +1) ends every rollout at the edge.
    tr.agent.act = lambda obs, deterministic=True: np.ones((len(obs), 2), dtype=np.float32)
    tr.train_epoch()
    arr = tr.buffer.arrays()
    np.testing.assert_array_equal(arr["patch_mask"], arr["edge"])
    assert arr["patch_mask"].sum() > 0
    batch = tr.sample_batch()
    assert batch["patch_mask"].dtype.is_floating_point is False


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in csv.DictReader(f)]


def test_same_seed_gives_identical_metrics(tmp_path):
    spec = GridRunSpec(agent="oracle", epochs=2, **TINY)
    a = run_gridworld(spec, tmp_path / "a", resume=False)
    b = run_gridworld(spec, tmp_path / "b", resume=False)
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    # ... and the seed is used: another seed gives another run (a run ignoring spec.seed passes the above)
    c = run_gridworld(dataclasses.replace(spec, seed=spec.seed + 1), tmp_path / "c", resume=False)
    assert _rows(c / "metrics.csv") != _rows(a / "metrics.csv")


def interrupted_then_resumed(spec: GridRunSpec, out, monkeypatch, device: str = "cpu"):
    """Run `spec` into `out`, killed during its last epoch (after the previous epoch's checkpoint), then start
    it again; checks that the second start trained only that epoch and kept the earlier rows. Returns the dir."""
    trained, kill, real_epoch = [], [True], MBPO.train_epoch

    def killed_in_last_epoch(self, *args, **kwargs):
        if self.epoch == spec.epochs - 1 and kill[0]:
            raise KeyboardInterrupt  # the session's hard end, mid-epoch
        trained.append(self.epoch + 1)
        return real_epoch(self, *args, **kwargs)

    monkeypatch.setattr(MBPO, "train_epoch", killed_in_last_epoch)
    with pytest.raises(KeyboardInterrupt):
        run_gridworld(spec, out, device=device, resume=False)
    cut = out / spec.run_name
    assert trained == list(range(1, spec.epochs)) and not (cut / "policy.pt").exists()  # stopped unfinished
    earlier = (cut / "metrics.csv").read_text()
    trained.clear()
    kill[0] = False
    resumed = run_gridworld(spec, out, device=device, resume=True)
    assert trained == [spec.epochs]  # only the missing epoch was trained again, from the checkpoint
    assert (resumed / "metrics.csv").read_text().startswith(earlier)  # the earlier rows (timings too) kept
    return resumed


def test_save_stop_resume_equals_uninterrupted(tmp_path, monkeypatch):
    """A run killed during epoch 3 and started again ends with the uninterrupted run's metrics."""
    spec = GridRunSpec(agent="ravl", num_critics=3, eta=1.0, epochs=3, **TINY)
    full = run_gridworld(spec, tmp_path / "full", resume=False)
    resumed = interrupted_then_resumed(spec, tmp_path / "cut", monkeypatch)
    assert _rows(resumed / "metrics.csv") == _rows(full / "metrics.csv")


def test_a_run_extended_past_an_off_grid_end_measures_what_a_run_trained_that_far_at_once_measures(tmp_path):
    """A run's last epoch is measured even off the diagnostics' every-epoch grid; extending the run past it must
    not shift the diagnostics' samples of the epochs after it (training itself never depended on them)."""
    tiny = {**TINY, "diag_every": 3}
    run = run_gridworld(GridRunSpec(agent="sac", epochs=2, **tiny), tmp_path / "ext", resume=False)
    run_gridworld(GridRunSpec(agent="sac", epochs=4, **tiny), tmp_path / "ext", resume=True)
    fresh = run_gridworld(GridRunSpec(agent="sac", epochs=4, **tiny), tmp_path / "fresh", resume=False)
    extended, once = _rows(run / "metrics.csv"), _rows(fresh / "metrics.csv")
    assert extended[1]["q_err_other"] != "nan" and once[1]["q_err_other"] == "nan"  # epoch 2: the first end
    timing = ("wall_s", "cpu_s", "collect_s")
    for e in (0, 2, 3):
        assert {k: v for k, v in extended[e].items() if k not in timing} == \
            {k: v for k, v in once[e].items() if k not in timing}, f"epoch {e + 1}"


def _kill_in_epoch(epoch: int, monkeypatch) -> None:
    """MBPO.train_epoch raises KeyboardInterrupt (a session's hard end) when it starts epoch `epoch`."""
    real_epoch = MBPO.train_epoch

    def killed(self, *args, **kwargs):
        if self.epoch == epoch - 1:
            raise KeyboardInterrupt
        return real_epoch(self, *args, **kwargs)

    monkeypatch.setattr(MBPO, "train_epoch", killed)


def test_no_resume_starts_over_even_if_killed_before_its_first_checkpoint(tmp_path, monkeypatch):
    """`--no-resume` over a finished run, killed in its first epoch: nothing of the old run may survive, or the
    next plain start would resume the old checkpoint under the new run's first rows (and its policy.pt
    would pass for the unfinished run's)."""
    spec = GridRunSpec(agent="sac", epochs=2, **TINY)
    fresh = run_gridworld(spec, tmp_path / "fresh", resume=False)
    run_gridworld(spec, tmp_path, resume=False)
    trained, real_epoch = [], MBPO.train_epoch
    _kill_in_epoch(1, monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        run_gridworld(spec, tmp_path, resume=False)
    run = tmp_path / spec.run_name
    assert sorted(p.name for p in run.iterdir()) == ["spec.json"]

    def counted(self, *args, **kwargs):
        trained.append(self.epoch + 1)
        return real_epoch(self, *args, **kwargs)

    monkeypatch.setattr(MBPO, "train_epoch", counted)
    run_gridworld(spec, tmp_path, resume=True)
    assert trained == [1, 2]  # started over, not continued from the old run's checkpoint
    assert _rows(run / "metrics.csv") == _rows(fresh / "metrics.csv")


def test_a_run_continued_to_more_epochs_is_not_finished_while_it_trains(tmp_path, monkeypatch):
    """Run names leave out the epochs: a finished run continued to more epochs must drop its final files when it
    starts training, or a crash before the new end would leave it looking finished (and archived as such)."""
    from agents.study_claims import is_finished

    short, longer = GridRunSpec(agent="sac", epochs=1, **TINY), GridRunSpec(agent="sac", epochs=2, **TINY)
    run = run_gridworld(short, tmp_path, resume=False)
    assert is_finished(run, short)
    _kill_in_epoch(2, monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        run_gridworld(longer, tmp_path, resume=True)
    assert not any((run / n).exists() for n in ("history.pt", "policy.pt", "critics.pt"))
    assert not is_finished(run, longer) and not is_finished(run, short)


def test_a_run_ships_its_final_policy_apart_from_the_checkpoint(tmp_path):
    from eor_envs.evaluation import as_policy

    spec = GridRunSpec(agent="sac", epochs=1, **TINY)
    run = run_gridworld(spec, tmp_path, resume=False)
    obs = np.random.default_rng(0).uniform(-10, 10, (32, 2)).astype(np.float32)
    from_policy, from_checkpoint = as_policy(run / "policy.pt"), as_policy(run / "checkpoint.pt")
    np.testing.assert_array_equal(from_policy(obs), from_checkpoint(obs))
    assert (run / "policy.pt").stat().st_size < (run / "checkpoint.pt").stat().st_size / 10


def test_a_run_records_the_env_it_trained_in_by_id_and_kwargs(tmp_path):
    """k = 3 has no registered variant: env_id alone (the k = 10 env's) would hide it."""
    import gymnasium as gym
    import torch

    spec = GridRunSpec(agent="sac", epochs=1, **{**TINY, "k": 3}, goal=(2.0, 6.0))
    run = run_gridworld(spec, tmp_path, resume=False)
    meta = json.loads((run / "spec.json").read_text())
    assert meta["env_kwargs"] == {"rollout_length": 3, "goal": [2.0, 6.0]}
    assert torch.load(run / "policy.pt", weights_only=False)["env_kwargs"] == {"rollout_length": 3, "goal": (2.0, 6.0)}
    env = gym.make_vec(meta["env_id"], num_envs=2, vectorization_mode="vector_entry_point", **meta["env_kwargs"])
    assert env.rollout_length == 3 and tuple(env.dynamics.params.goal) == (2.0, 6.0)
    assert GridRunSpec(agent="sac", k=5).env_kwargs == {}  # the registered K5 variant says it by its id


def test_a_run_records_its_thread_count_and_repeats_at_it(tmp_path):
    """`eor reproduce gridworld --threads 2`: spec.json says how the run was computed, and the same count
    gives the same metrics (between counts RAVL's last bits may differ, so no claim is made there)."""
    import torch

    spec, before = GridRunSpec(agent="ravl", num_critics=3, eta=1.0, epochs=1, **TINY), torch.get_num_threads()
    try:
        a = run_gridworld(spec, tmp_path / "a", resume=False, threads=2)
        b = run_gridworld(spec, tmp_path / "b", resume=False, threads=2)
    finally:
        torch.set_num_threads(before)  # the process's count, for the tests after this one
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    stored = json.loads((a / "spec.json").read_text())
    assert (stored["threads"], stored["device"]) == (2, "cpu")
    assert [(s["device"], s["threads"]) for s in stored["computed_with"]] == [("cpu", 2)]
    assert GridRunSpec.from_json(stored) == spec


def test_spec_json_lists_every_thread_count_a_resumed_run_was_computed_with(tmp_path):
    import torch

    spec, before = GridRunSpec(agent="sac", epochs=1, **TINY), torch.get_num_threads()
    try:
        run_gridworld(spec, tmp_path, resume=False, threads=2)
        longer = GridRunSpec(agent="sac", epochs=2, **TINY)
        assert longer.run_name == spec.run_name  # epochs are not in the name: the run continues
        run = run_gridworld(longer, tmp_path, resume=True, threads=1)
        stored = json.loads((run / "spec.json").read_text())
        assert stored["threads"] == 1
        starts = stored["computed_with"]
        assert [(s["device"], s["threads"]) for s in starts] == [("cpu", 2), ("cpu", 1)]
        assert starts[0]["code"] == starts[1]["code"] == code_version() and starts[0]["cpu"] == starts[1]["cpu"]
        run_gridworld(longer, tmp_path, resume=False, threads=1)  # started over: only this start
        assert json.loads((run / "spec.json").read_text())["computed_with"] == [starts[1]]
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow  # ~15 s on a free core
def test_sac_learns_the_grid_world_through_the_rollout_loop(tmp_path):
    """The whole loop learns when the task is learnable: goal (2, 4) inside the 5-step reach box, alpha fixed
    at 0.1 (the study's settings where SAC learns, at a small budget: 2,000 rollouts and 300 updates per epoch,
    2 x 32 networks). Seeds 0-2 reached ~26 (the optimal policy's return from mu0 for this goal) by epoch 8-9;
    the test asks 90 % of it by epoch 12 in seed 0."""
    from eor_envs.gridworld.core import GridWorldParams
    from eor_envs.gridworld.values import estimate_reference_returns

    spec = GridRunSpec(agent="sac", k=5, goal=(2.0, 4.0), hidden=32, layers=2, num_rollouts=2000,
                       updates_per_epoch=300, epochs=12, lr=1e-3, alpha=0.1, diag_every=100, checkpoint_every=100)
    run = run_gridworld(spec, tmp_path, resume=False)
    with open(run / "metrics.csv", newline="") as f:
        returns = [float(r["return_mean"]) for r in csv.DictReader(f)]
    optimal, random = (estimate_reference_returns(20_000, params=GridWorldParams(goal=spec.goal))[p][0]
                       for p in ("optimal", "random"))
    assert returns[0] < 0.2 * optimal  # it starts far from the optimum...
    assert returns[-1] > 0.9 * optimal > 10 * random  # ...and ends near it


def test_a_run_trained_past_the_asked_epochs_is_reused_not_cut_back(tmp_path):
    """`eor reproduce gridworld` on a run directory trained further than its preset (e.g. continued to 300 epochs):
    reused as finished, as the study's workers do, not refused (a run is never cut back) nor relabelled."""
    from agents.reproduce import _worker

    tiny = {"hidden": 16, "layers": 2, "num_rollouts": 32, "updates_per_epoch": 5, "diag_every": 1}
    run = run_gridworld(GridRunSpec(agent="sac", epochs=2, **tiny), tmp_path, resume=False)
    spec_json = (run / "spec.json").read_text()
    assert _worker((GridRunSpec(agent="sac", epochs=1, **tiny), tmp_path, "cpu", True, 1)) == str(run)
    assert (run / "spec.json").read_text() == spec_json and json.loads(spec_json)["epochs"] == 2
    with pytest.raises(ValueError, match="trained 2 epochs, more than the 1 asked for"):  # the loop itself refuses
        run_gridworld(GridRunSpec(agent="sac", epochs=1, **tiny), tmp_path, resume=True)
