"""Ensemble training: learning lowers held-out NLL, early stopping, elites, resumable checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from eor_envs.hardware import cpu_has_native_bf16
from eor_envs.learned.ensemble import EnsembleConfig, GaussianEnsemble
from eor_envs.learned.training import TrainConfig, holdout_scores, make_training_arrays, train_ensemble

from .conftest import TINY_CONFIG


def _transitions(episodes):
    obs = np.concatenate([e["observations"][:-1] for e in episodes])
    nxt = np.concatenate([e["observations"][1:] for e in episodes])
    return {"observations": obs, "next_observations": nxt,
            "actions": np.concatenate([e["actions"] for e in episodes]),
            "rewards": np.concatenate([e["rewards"] for e in episodes]),
            "terminals": np.concatenate([e["terminations"] for e in episodes])}


def test_training_lowers_heldout_nll_and_mse(episodes):
    result = train_ensemble(_transitions(episodes), dataclasses.replace(TINY_CONFIG, max_epochs=8))
    assert np.all(result.holdout_nll < result.initial_holdout_nll - 0.05)
    first = np.asarray(result.history[0]["holdout_mse"])
    assert np.all(result.holdout_mse < first)
    assert result.samples_per_s > 0


def test_elites_are_the_best_heldout_members(episodes):
    result = train_ensemble(_transitions(episodes), TINY_CONFIG)
    elites = result.model.elites.numpy()
    assert len(set(elites)) == TINY_CONFIG.num_elites
    rest = np.setdiff1d(np.arange(TINY_CONFIG.num_members), elites)
    assert result.holdout_mse[elites].max() <= result.holdout_mse[rest].min()


def test_early_stopping_after_patience_epochs_without_improvement(episodes):
    # lr = 1e-12: no member can improve by 1%, so training stops after 1 + patience epochs.
    cfg = dataclasses.replace(TINY_CONFIG, lr=1e-12, max_epochs=50, patience=3)
    result = train_ensemble(_transitions(episodes), cfg)
    assert len(result.history) == 4
    assert [r["since_update"] for r in result.history] == [0, 1, 2, 3]


def test_each_member_keeps_its_best_weights(episodes):
    # lr high enough to make held-out MSE go up and down: the kept MSE is each member's minimum.
    cfg = dataclasses.replace(TINY_CONFIG, lr=3e-2, max_epochs=6, improvement_threshold=0.0)
    result = train_ensemble(_transitions(episodes), cfg)
    per_epoch = np.array([r["holdout_mse"] for r in result.history])
    assert (per_epoch.argmin(axis=0) != len(per_epoch) - 1).any(), "premise: some member's best is not its last"
    np.testing.assert_allclose(result.holdout_mse, per_epoch.min(axis=0), rtol=1e-5)


def test_resumed_training_equals_uninterrupted(episodes, tmp_path):
    tr = _transitions(episodes)
    cfg = dataclasses.replace(TINY_CONFIG, max_epochs=4)
    straight = train_ensemble(tr, cfg)
    ckpt = tmp_path / "run.ckpt"

    def interrupt(record):
        if record["epoch"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_ensemble(tr, cfg, checkpoint_path=ckpt, callback=interrupt)
    assert ckpt.exists()
    seen = []
    resumed = train_ensemble(tr, cfg, checkpoint_path=ckpt, callback=lambda record: seen.append(record["epoch"]))
    assert seen == [3, 4]  # it went on from epoch 2's checkpoint, not from scratch
    assert not ckpt.exists()  # removed once training finished
    assert len(resumed.history) == 4
    for k, v in straight.model.state_dict().items():
        torch.testing.assert_close(resumed.model.state_dict()[k], v, rtol=0, atol=0)


def test_checkpoint_of_another_run_is_refused(episodes, tmp_path):
    tr = _transitions(episodes)
    ckpt = tmp_path / "run.ckpt"

    def interrupt(record):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_ensemble(tr, TINY_CONFIG, checkpoint_path=ckpt, callback=interrupt, identity={"dataset_id": "a"})
    with pytest.raises(ValueError, match="another training run"):
        train_ensemble(tr, TINY_CONFIG, checkpoint_path=ckpt, identity={"dataset_id": "b"})


def test_same_seed_same_model(episodes):
    tr = _transitions(episodes)
    cfg = dataclasses.replace(TINY_CONFIG, max_epochs=1)
    a, b = train_ensemble(tr, cfg), train_ensemble(tr, cfg)
    c = train_ensemble(tr, dataclasses.replace(cfg, seed=1))
    w = lambda r: r.model.layers[0].weight  # noqa: E731
    assert torch.equal(w(a), w(b)) and not torch.equal(w(a), w(c))


@pytest.mark.parametrize(("n", "held_out"), [(600, 120), (6000, 1000)])
def test_heldout_split_is_min_20_percent_or_1000(n, held_out):
    rng = np.random.default_rng(0)
    tr = {"observations": rng.normal(size=(n, 2)), "next_observations": rng.normal(size=(n, 2)),
          "actions": rng.normal(size=(n, 1)), "rewards": rng.normal(size=n)}
    cfg = TrainConfig(hidden=(8,), weight_decays=(0.0, 0.0), max_epochs=1, batch_size=1024,
                      num_members=2, num_elites=1)
    result = train_ensemble(tr, cfg)
    assert (result.num_holdout, result.num_train) == (held_out, n - held_out)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="lack 'rewards'"):
        make_training_arrays({"observations": np.zeros((3, 2)), "actions": np.zeros((3, 1)),
                              "next_observations": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="NaN or inf"):
        make_training_arrays({"observations": np.full((3, 2), np.nan), "actions": np.zeros((3, 1)),
                              "next_observations": np.zeros((3, 2)), "rewards": np.zeros(3)})
    with pytest.raises(ValueError, match="num_elites"):
        EnsembleConfig(obs_dim=2, act_dim=1, num_members=3, num_elites=4)
    with pytest.raises(ValueError, match="weight_decays"):
        TrainConfig(hidden=(8, 8)).ensemble_config(2, 1)


def test_holdout_scores_shape_and_nll_of_a_perfect_mean():
    model = GaussianEnsemble(EnsembleConfig(obs_dim=2, act_dim=1, num_members=3, num_elites=2,
                                            hidden=(4,), weight_decays=(0.0, 0.0)))
    x = torch.randn(10, 3)
    with torch.no_grad():
        mean, logvar = model(x)
    mse, nll = holdout_scores(model, x, mean[0])
    assert mse.shape == nll.shape == (3,) and mse[0] == 0.0
    expected = 0.5 * (logvar[0] + np.log(2 * np.pi)).mean().item()
    assert nll[0] == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("fused", [True, False])
def test_inference_forward_matches_the_training_forward(fused, monkeypatch, expect_bf16_emulation):
    from eor_envs.learned import ensemble

    if not fused:
        monkeypatch.setattr(ensemble, "_fused_linear_available", lambda dtype=torch.float32: False)
    model = GaussianEnsemble(EnsembleConfig(obs_dim=5, act_dim=2), seed=3).eval()
    model.set_standardizer(torch.randn(100, 7) * 3 + 1)
    x = torch.randn(300, 7)
    with torch.no_grad():
        mean, logvar = model(x)
    fwd = ensemble.InferenceForward(model)
    assert fwd.fused == (fused and ensemble._fused_linear_available())
    m2, lv2 = fwd(x)
    torch.testing.assert_close(m2, mean, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(lv2, logvar, rtol=1e-4, atol=1e-5)
    with expect_bf16_emulation():
        bf16 = ensemble.InferenceForward(model, torch.bfloat16)
    m3, _ = bf16(x)
    assert m3.dtype == torch.float32 and not torch.equal(m3, mean)
    if not cpu_has_native_bf16():  # oneDNN cannot build a fused bf16 linear there: the model's own forward runs
        assert not ensemble._fused_linear_available(torch.bfloat16) and not bf16.fused
    # Relative to the outputs' own scale (an untrained model's means are ~1e-3, so an absolute 0.1 would
    # accept zeros or members swapped): bf16's 8-bit mantissa keeps this within a few per cent.
    scale = mean.abs().max()
    assert (m3 - mean).abs().max() <= 0.05 * scale, ((m3 - mean).abs().max(), scale)


def test_a_diverged_training_stops_with_an_error(episodes):
    tr = _transitions(episodes)
    tr["rewards"] = tr["rewards"].copy()
    cfg = dataclasses.replace(TINY_CONFIG, max_epochs=3)
    tr["rewards"][:] = 1e30  # the targets overflow float32: the held-out MSE is inf
    with pytest.raises(ValueError, match="held-out MSE is not finite at epoch 1"):
        train_ensemble(tr, cfg)


def test_the_cli_removes_the_checkpoint_only_after_the_model_is_saved(dataset, tmp_path):
    import eor_envs.learned.model_file as model_file
    from eor_envs.cli import main

    out = tmp_path / "m.pt"
    args = ["model", "train", "--dataset", dataset, "--out", str(out), "--max-epochs", "1", "--hidden", "8", "8",
            "--batch-size", "128", "--no-progress"]

    def failing_save(*a, **k):
        raise OSError("disk full")

    with pytest.MonkeyPatch.context() as mp:  # (not the `monkeypatch` fixture: undoing it drops the dataset root)
        mp.setattr(model_file, "save_model", failing_save)
        assert main(args) == 2
    assert (tmp_path / "m.pt.ckpt").exists() and not out.exists()  # the finished training is kept
    assert main(args) == 0 and out.exists() and not (tmp_path / "m.pt.ckpt").exists()
