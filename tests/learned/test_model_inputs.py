"""The learned model's inputs and files: bad settings and data are refused by name, a member that diverges is an
error, and what save_model writes load_model reads back intact (found by review, 2026-12-22)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from eor_envs.learned import training
from eor_envs.learned.ensemble import EnsembleConfig, GaussianEnsemble, InferenceForward
from eor_envs.learned.model_file import load_model, save_model
from eor_envs.learned.training import TrainConfig, make_training_arrays, train_ensemble

from .conftest import TINY_CONFIG


def _synthetic(n=400, seed=0):
    rng = np.random.default_rng(seed)
    obs, act = rng.normal(size=(n, 3)), rng.uniform(-1, 1, (n, 1))
    return {"observations": obs, "actions": act, "next_observations": obs + 0.1 * act, "rewards": obs[:, 0]}


@pytest.mark.parametrize("field, value", [
    ("improvement_threshold", 1.0),  # the first epoch compared against NaN: the initial weights came back
    ("improvement_threshold", -0.5),  # every epoch "improved": early stopping never fired
    ("lr", float("nan")), ("lr", float("inf")), ("lr", 0.0), ("logvar_bound_coef", -5.0),
    ("max_epochs", 2.5), ("patience", 2.5), ("batch_size", True), ("seed", -1),
])
def test_train_config_refuses_a_setting_that_would_not_train(field, value):
    with pytest.raises(ValueError, match=f"TrainConfig.{field} must be"):
        TrainConfig(**{field: value})


@pytest.mark.parametrize("key, value, message", [
    ("observations", np.ones((400, 3), dtype=bool), r"transitions\['observations'\] must be real numbers"),
    ("observations", np.ones((400, 3), dtype=complex), "must be real numbers, got dtype complex128"),
    ("actions", np.full((400, 1), "1.0"), r"transitions\['actions'\] must be real numbers"),
    ("rewards", np.zeros((200, 2)), r"rewards must be \[n\] or \[n, 1\], got shape \(200, 2\)"),
])
def test_training_data_of_the_wrong_kind_is_refused(key, value, message):
    with pytest.raises(ValueError, match=message):
        make_training_arrays({**_synthetic(), key: value})


def test_rewards_as_a_column_are_rewards():
    tr = _synthetic()
    a = make_training_arrays(tr)
    b = make_training_arrays({**tr, "rewards": tr["rewards"][:, None]})
    np.testing.assert_array_equal(a[1], b[1])


def test_a_member_diverging_after_finite_epochs_stops_training(monkeypatch):
    """One member's NaN spreads through the shared log-variance bounds; the snapshots would not restore them."""
    calls, real = [], training.nll_loss

    def poisoned(model, x, y, coef):
        calls.append(1)
        if len(calls) == 10:  # in the second epoch (2 batches per epoch here)
            with torch.no_grad():
                model.layers[0].weight[1].fill_(float("nan"))
        return real(model, x, y, coef)

    monkeypatch.setattr(training, "nll_loss", poisoned)
    cfg = dataclasses.replace(TINY_CONFIG, batch_size=256, max_epochs=20, patience=20)
    with pytest.raises(ValueError, match=r"held-out MSE is not finite at epoch \d+ \(members \[.*1.*\]\): training"):
        train_ensemble(_synthetic(), cfg)
    assert len(calls) > 2  # not refused before it trained


def test_a_half_precision_file_keeps_the_standardizer_and_numpy_info(tmp_path):
    model = GaussianEnsemble(EnsembleConfig(obs_dim=3, act_dim=1, hidden=(8,), weight_decays=(0.0, 0.0)), seed=0)
    x = torch.randn(50, 4, dtype=torch.float64)
    x[:, 2] = 0.5 + 1e-8 * torch.randn(50, dtype=torch.float64)  # std ~1e-8: 0 in float16
    model.set_standardizer(x.float())
    assert 0 < model.input_std[2] < 1e-6
    path = tmp_path / "m.pt"
    save_model(path, model, "eor/hopper/random-v0", "abc", info={"holdout_mse": np.arange(3.0), "n": np.int64(5)},
               weight_dtype=torch.float16)
    blob = torch.load(path, weights_only=True)
    assert blob["state_dict"]["layers.0.weight"].dtype == torch.float16
    assert blob["state_dict"]["input_std"].dtype == torch.float32
    saved = load_model(path)
    assert saved.info == {"holdout_mse": [0.0, 1.0, 2.0], "n": 5}
    torch.testing.assert_close(saved.model.input_std, model.input_std, rtol=0, atol=0)
    with torch.no_grad():
        assert torch.isfinite(saved.model(torch.randn(5, 4))[0]).all()
    with pytest.raises(ValueError, match="cannot save the model: info holds a object"):
        save_model(tmp_path / "bad.pt", model, "eor/hopper/random-v0", "abc", info={"x": object()})
    assert not (tmp_path / "bad.pt").exists()


def test_elites_must_be_members(tmp_path):
    model = GaussianEnsemble(EnsembleConfig(obs_dim=3, act_dim=1, hidden=(8,), weight_decays=(0.0, 0.0)), seed=0)
    for bad in ([0, 1, 2, 3, 9], [0, 1, 2, 3, -1], [0.0, 1, 2, 3, 4]):
        with pytest.raises(ValueError, match=r"elites must be 5 distinct member indices in \[0, 7\)"):
            model.set_elites(bad)
    model.set_elites(np.array([6, 5, 4, 3, 2]))
    save_model(tmp_path / "m.pt", model, "eor/hopper/random-v0", "abc")
    blob = torch.load(tmp_path / "m.pt", weights_only=True)
    blob["state_dict"]["elites"] = torch.tensor([0, 1, 2, 3, 9])
    torch.save(blob, tmp_path / "m.pt")
    with pytest.raises(ValueError, match="not an eor learned-model file .*a damaged field .*elites must be"):
        load_model(tmp_path / "m.pt")


def test_the_inference_forward_is_a_snapshot_of_the_model():
    model = GaussianEnsemble(EnsembleConfig(obs_dim=3, act_dim=1, hidden=(8,), weight_decays=(0.0, 0.0)), seed=0)
    fwd = InferenceForward(model)
    x = torch.randn(6, 4)
    before = fwd(x)[0].clone()
    model.set_standardizer(torch.randn(50, 4) * 5 + 3)  # the model edited afterwards (retrained, say)
    with torch.no_grad():
        model.layers[0].weight.mul_(2)
    torch.testing.assert_close(fwd(x)[0], before, rtol=0, atol=0)
