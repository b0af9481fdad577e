"""The learned-model envs: one step by hand from the saved weights, penalties, termination,
dataset refusal, check_env, seeding, and the registered ids."""

from __future__ import annotations

import copy
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import eor_envs  # noqa: F401  (registers the ids)
from eor_envs.learned.datasets import load_transitions, transitions_checksum, transitions_content
from eor_envs.learned.ensemble import EnsembleConfig, GaussianEnsemble
from eor_envs.learned.env import make_model_env, make_model_vector_env
from eor_envs.learned.model_file import check_dataset, load_model, save_model
from eor_envs.learned.penalties import mopo_penalty

from .conftest import DATASET_ID, OTHER_DATASET_ID, write_minari_dataset


def _softplus(x):
    return np.logaddexp(0.0, x)


def _hand_forward(path, obs, act):
    """Members' mean and std of (s', r) computed in float64 NumPy from the saved file alone."""
    blob = torch.load(path, weights_only=True)
    sd = {k: v.double().numpy() for k, v in blob["state_dict"].items() if v.is_floating_point()}
    x = (np.concatenate([obs, act], axis=1) - sd["input_mean"]) / sd["input_std"]
    n_layers = len(blob["config"]["hidden"]) + 1
    h = np.broadcast_to(x, (blob["config"]["num_members"], *x.shape))
    for i in range(n_layers):
        h = h @ sd[f"layers.{i}.weight"] + sd[f"layers.{i}.bias"]
        if i < n_layers - 1:
            h = h / (1.0 + np.exp(-h))  # SiLU
    d = obs.shape[1] + 1
    mean, logvar = h[..., :d].copy(), h[..., d:]
    logvar = sd["max_logvar"] - _softplus(sd["max_logvar"] - logvar)
    logvar = sd["min_logvar"] + _softplus(logvar - sd["min_logvar"])
    mean[..., :-1] += obs
    return mean, np.exp(0.5 * logvar), blob["state_dict"]["elites"].numpy()


def test_step_matches_a_hand_computation_from_the_saved_weights(dataset, tiny_model):
    env = make_model_vector_env(6, dataset_id=dataset, model_path=tiny_model, penalty="mopo", penalty_coef=0.7)
    obs0 = load_transitions(dataset)["observations"][:6]
    obs, _ = env.reset(seed=5, options={"observations": obs0})
    np.testing.assert_array_equal(obs, obs0)
    rng = copy.deepcopy(env.np_random)  # the env's seeded generator, as step will consume it
    act = np.random.default_rng(1).uniform(-1, 1, size=(6, 3)).astype(np.float32)
    nxt, rew, term, trunc, info = env.step(act)

    mean, std, elites = _hand_forward(tiny_model, obs0, act.astype(np.float64))
    pick = elites[rng.integers(0, len(elites), size=6)]  # documented order: elite, then noise
    noise = rng.standard_normal((6, 12), dtype=np.float32).astype(np.float64)
    sample = mean[pick, np.arange(6)] + std[pick, np.arange(6)] * noise
    penalty = np.linalg.norm(std, axis=-1).max(axis=0)
    np.testing.assert_array_equal(info["elite"], pick)
    np.testing.assert_allclose(nxt, sample[:, :-1], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(info["unpenalized_reward"], sample[:, -1], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(info["penalty"], penalty, rtol=1e-4)
    np.testing.assert_allclose(rew, sample[:, -1] - 0.7 * penalty, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(info["member_means"], mean.transpose(1, 0, 2), rtol=1e-4, atol=1e-4)
    task = env.task
    np.testing.assert_array_equal(term, task.termination_from_obs(nxt))
    assert not trunc.any() and np.all(info["rollout_step"] == 1)


def test_env_penalty_is_the_mopo_function_of_the_predictions(dataset, tiny_model):
    env = make_model_vector_env(32, dataset_id=dataset, model_path=tiny_model, penalty="mopo")
    obs, _ = env.reset(seed=0)
    act = np.zeros((32, 3), dtype=np.float32)
    means, stds = env.dynamics.predict(obs, act)
    _, rew, _, _, info = env.step(act)
    np.testing.assert_allclose(info["penalty"], mopo_penalty(means, stds).numpy(), rtol=1e-6)
    np.testing.assert_allclose(rew, info["unpenalized_reward"] - info["penalty"], rtol=1e-6)


def _falling_model(dataset_id, path):
    """A hand-set 1-hidden-layer model whose mean drops the torso height z by 0.12 per step (std ~7e-3)."""
    cfg = EnsembleConfig(obs_dim=11, act_dim=3, num_members=3, num_elites=2, hidden=(4,), weight_decays=(0, 0))
    model = GaussianEnsemble(cfg)
    with torch.no_grad():
        model.layers[1].weight.zero_()
        model.layers[1].bias.zero_()
        model.layers[1].bias[:, 0, 0] = -0.12  # delta z
        model.layers[1].bias[:, 0, 11] = 1.0  # reward
        model.layers[1].bias[:, 0, 12:] = -50.0  # logvar -> the soft minimum, about -10
    save_model(path, model, dataset_id, transitions_checksum(load_transitions(dataset_id)))


def test_rollouts_stop_at_termination(dataset, tmp_path):
    _falling_model(dataset, tmp_path / "falling.pt")
    env = make_model_vector_env(2, dataset_id=dataset, model_path=tmp_path / "falling.pt", rollout_length=5)
    start = np.zeros((2, 11))
    start[:, 0] = [1.0, 5.0]  # z: 1.0 falls below 0.7 at step 3 (0.88, 0.76, 0.64); 5.0 never does
    env.reset(seed=0, options={"observations": start})
    steps = [env.step(np.zeros((2, 3))) for _ in range(5)]
    terms = np.array([s[2] for s in steps])
    truncs = np.array([s[3] for s in steps])
    assert terms[:, 0].tolist() == [False, False, True, True, True]  # stays done
    assert not terms[:, 1].any() and truncs[:, 1].tolist() == [False] * 4 + [True]
    assert not truncs[:, 0].any()
    frozen = [s[0][0] for s in steps[2:]]
    assert all(np.array_equal(frozen[0], o) for o in frozen)  # no movement once terminated
    assert [float(s[1][0]) for s in steps[3:]] == [0.0, 0.0]
    np.testing.assert_allclose([s[1][0] for s in steps[:3]], 1.0, atol=0.05)
    _, rew, _, _, info = env.step(np.zeros((2, 3)))  # every env is done: nothing runs, same info keys
    assert set(info) == set(steps[0][4]) and (rew == 0).all()
    assert info["member_means"].shape == steps[0][4]["member_means"].shape and not info["penalty"].any()


def test_model_is_refused_with_another_dataset(dataset, tiny_model, other_episodes):
    write_minari_dataset(OTHER_DATASET_ID, other_episodes)
    with pytest.raises(ValueError, match="trained on dataset 'eor/hopper/random-v0', not 'eor/hopper/medium-v0'"):
        make_model_vector_env(2, dataset_id=OTHER_DATASET_ID, model_path=tiny_model)
    # e.g. eor/HalfCheetahModel-v0 with a hopper model and no dataset: the model is what is wrong
    with pytest.raises(ValueError, match=r"is a hopper model \(trained on 'eor/hopper/random-v0'\), not a halfcheetah"):
        make_model_vector_env(2, task="halfcheetah", model_path=tiny_model)
    with pytest.raises(ValueError, match="model .* was trained on dataset 'eor/hopper/random-v0', not 'eor/gridworld/"
                                         "random-v0'; models are of MuJoCo datasets' dynamics"):  # no `eor model train`
        make_model_vector_env(2, dataset_id="eor/gridworld/random-v0", model_path=tiny_model)
    with pytest.raises(ValueError, match="is a directory, not a learned model file"):
        make_model_vector_env(2, dataset_id=DATASET_ID, model_path=tiny_model.parent)


def test_model_is_refused_with_a_changed_dataset(tiny_model, other_episodes):
    write_minari_dataset(DATASET_ID, other_episodes)  # same id, other content
    with pytest.raises(ValueError, match="different version"):
        make_model_vector_env(2, dataset_id=DATASET_ID, model_path=tiny_model)


def test_missing_model_and_missing_arguments_are_clear_errors(dataset, tmp_path):
    with pytest.raises(ValueError, match="needs dataset_id"):
        make_model_vector_env(2)
    with pytest.raises(FileNotFoundError, match="eor model train"):
        make_model_vector_env(2, dataset_id=dataset, model_path=tmp_path / "none.pt")


def test_check_env_on_the_single_env_form(dataset, tiny_model):
    env = gym.make("eor/HopperModel-v0", model_path=tiny_model, penalty="mopo")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity")
        check_env(env.unwrapped)
    assert env.unwrapped.vector_env.dataset_id == DATASET_ID  # taken from the model file


def test_same_seed_same_rollout_and_reset_from_oracle_states(dataset, tiny_model):
    def run(seed):
        env = gym.make_vec("eor/HopperModel-v0", num_envs=16, model_path=tiny_model, rollout_length=3)
        out = [env.reset(seed=seed)[0]]
        acts = np.random.default_rng(0).uniform(-1, 1, size=(3, 16, 3))
        out += [env.step(a)[0] for a in acts]
        return np.stack(out)

    assert np.array_equal(run(3), run(3)) and not np.array_equal(run(3), run(4))
    tr = load_transitions(dataset)
    single = make_model_env(model_path=tiny_model)
    obs, _ = single.reset(seed=0, options={"qpos": tr["qpos"][7], "qvel": tr["qvel"][7]})
    np.testing.assert_allclose(obs, tr["observations"][7], rtol=0, atol=0)


def test_bfloat16_predictions_are_close_to_float32(dataset, tiny_model, expect_bf16_emulation):
    f32 = make_model_vector_env(64, dataset_id=dataset, model_path=tiny_model)
    with expect_bf16_emulation():
        b16 = make_model_vector_env(64, dataset_id=dataset, model_path=tiny_model, dtype="bfloat16")
    obs, _ = f32.reset(seed=0)
    act = np.zeros((64, 3))
    m32, s32 = f32.dynamics.predict(obs, act)
    m16, s16 = b16.dynamics.predict(obs, act)
    assert not torch.equal(m32, m16)
    torch.testing.assert_close(m16, m32, rtol=0.05, atol=0.05)
    assert f32.dynamics.model.layers[0].weight.dtype == torch.float32  # the fp32 env's model is untouched


def test_bad_arguments_raise_value_errors(dataset, tiny_model):
    with pytest.raises(ValueError, match="unknown penalty"):
        make_model_vector_env(2, dataset_id=dataset, model_path=tiny_model, penalty="bogus")
    with pytest.raises(ValueError, match="dtype"):
        make_model_vector_env(2, dataset_id=dataset, model_path=tiny_model, dtype="float16")
    env = make_model_vector_env(2, dataset_id=dataset, model_path=tiny_model)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \[2, 3\]"):
        env.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, 3), np.nan))
    for kwargs, words in (({"penalty": "mopo", "penalty_coef": -5.0}, "penalty_coef must be a finite number >= 0"),
                          ({"penalty": "mopo", "penalty_coef": "a"}, "penalty_coef must be a finite number >= 0"),
                          ({"penalty": "mopo", "penalty_coef": True}, "penalty_coef must be a finite number >= 0"),
                          ({"penalty_coef": 2.0}, "penalty_coef=2.0 has no effect without a penalty"),
                          ({"deterministic": "no"}, "deterministic must be True or False"),
                          ({"chunk_size": 2.5}, "chunk_size must be an integer >= 1, got float"),
                          ({"num_envs": True}, "num_envs must be an integer >= 1, got bool")):
        kwargs = {"num_envs": 2, **kwargs}
        with pytest.raises(ValueError, match=words):
            make_model_vector_env(kwargs.pop("num_envs"), dataset_id=dataset, model_path=tiny_model, **kwargs)


def test_ids_are_registered_and_import_stays_light():
    assert {"eor/HopperModel-v0", "eor/HalfCheetahModel-v0", "eor/Walker2dModel-v0"} <= set(gym.registry)
    code = "import sys, eor_envs; assert 'torch' not in sys.modules, 'import eor_envs imported torch'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_registry_kwargs_build_every_model_id_without_data(tmp_path):
    from eor_envs.learned.testing import registry_make_kwargs

    kwargs = registry_make_kwargs(tmp_path)
    assert set(kwargs) == {"eor/HopperModel-v0", "eor/HalfCheetahModel-v0", "eor/Walker2dModel-v0"}
    for env_id, kw in kwargs.items():
        env = gym.make_vec(env_id, num_envs=3, **kw)
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            obs, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape))
        assert np.isfinite(obs).all() and trunc.all() and not term.any(), env_id


def _rebuilt_elsewhere(episodes, nudge: float | None = None) -> list[dict]:
    """The episodes as another CPU would have built them: one reward one ulp off (or off by `nudge`)."""
    eps = copy.deepcopy(episodes)
    r = np.asarray(eps[0]["rewards"], dtype=np.float64)
    r[0] = np.nextafter(r[0], np.inf) if nudge is None else r[0] + nudge
    eps[0]["rewards"] = r
    return eps


def load_transitions_of(episodes, root) -> dict:
    """The transitions of `episodes` written as the test dataset under another Minari root."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        write_minari_dataset(DATASET_ID, episodes)
        return load_transitions(DATASET_ID)


def test_a_model_accepts_its_dataset_rebuilt_with_other_rounding_and_nothing_else(episodes, tiny_model, tmp_path):
    write_minari_dataset(DATASET_ID, episodes)
    tr = load_transitions(DATASET_ID)
    model = load_model(tiny_model).model
    with_content, without = tmp_path / "with.pt", tmp_path / "without.pt"
    save_model(with_content, model, DATASET_ID, transitions_checksum(tr), dataset_content=transitions_content(tr))
    save_model(without, model, DATASET_ID, transitions_checksum(tr))
    rounded = load_transitions_of(_rebuilt_elsewhere(episodes), tmp_path / "rounded")
    changed = load_transitions_of(_rebuilt_elsewhere(episodes, nudge=1e-3), tmp_path / "changed")
    assert transitions_checksum(rounded) != transitions_checksum(tr)
    check_dataset(load_model(with_content), DATASET_ID, transitions_checksum(rounded), transitions_content(rounded))
    with pytest.raises(ValueError, match="different version"):  # a model file without the fingerprint
        check_dataset(load_model(without), DATASET_ID, transitions_checksum(rounded), transitions_content(rounded))
    with pytest.raises(ValueError, match="different version"):  # more than rounding
        check_dataset(load_model(with_content), DATASET_ID, transitions_checksum(changed), transitions_content(changed))


def test_shipped_models_find_their_fingerprint_by_checksum(episodes, tiny_model, tmp_path, monkeypatch):
    import json

    import eor_envs.learned.model_file as model_file

    saved = load_model(tiny_model)
    assert saved.dataset_content is None  # the session's tiny model predates fingerprints in files
    table = tmp_path / "dataset_content.json"
    table.write_text(json.dumps({saved.dataset_checksum: {"exact": "x", "floats": {}}}))
    monkeypatch.setattr(model_file, "SHIPPED_CONTENT", table)
    assert load_model(tiny_model).dataset_content == {"exact": "x", "floats": {}}


def test_a_non_finite_prediction_ends_the_rollout_like_a_diverged_simulation(dataset, tiny_model, monkeypatch):
    env = make_model_vector_env(4, dataset_id=dataset, model_path=tiny_model, penalty="mopo")
    obs0 = load_transitions(dataset)["observations"][:4]
    env.reset(seed=0, options={"observations": obs0})
    real = type(env.dynamics).predict_deltas

    def nan_in_row_2(self, obs, act):
        deltas, stds = real(self, obs, act)
        deltas = deltas.clone()  # (an inference-mode tensor)
        deltas[:, 2, 0] = float("nan")
        return deltas, stds

    monkeypatch.setattr(type(env.dynamics), "predict_deltas", nan_in_row_2)
    nxt, rew, term, _, info = env.step(np.zeros((4, 3), dtype=np.float32))
    assert info["diverged"].tolist() == [False, False, True, False]
    assert np.isfinite(nxt).all() and np.isfinite(rew).all() and np.isfinite(info["penalty"]).all()
    np.testing.assert_array_equal(nxt[2], obs0[2])  # the state is kept, the reward is 0, the rollout ends
    assert rew[2] == 0.0 and term[2]


def test_half_an_oracle_state_is_named(dataset, tiny_model):
    env = make_model_vector_env(2, dataset_id=dataset, model_path=tiny_model)
    with pytest.raises(ValueError, match="both qpos and qvel"):
        env.reset(options={"qpos": np.zeros((2, 6))})
    # the oracle's checks: each array's own shape (not a split whose sizes add up), finiteness even of the root x
    # that the observation drops, one batch size
    for qpos, qvel, words in ((np.zeros((2, 7)), np.zeros((2, 5)), r"qpos must have shape \[2, 6\]"),
                              (np.zeros((2, 12)), np.zeros((2, 0)), r"qpos must have shape \[2, 6\]"),
                              (np.zeros((2, 6)), np.zeros((3, 6)), r"qvel must have shape \[2, 6\]"),
                              (np.array([[np.nan, *[0.0] * 5]] * 2), np.zeros((2, 6)), "must be finite")):
        with pytest.raises(ValueError, match=words):
            env.reset(options={"qpos": qpos, "qvel": qvel})


def test_a_registered_penalty_of_the_wrong_shape_is_named(dataset, tiny_model, monkeypatch):
    from eor_envs.learned import penalties

    monkeypatch.setattr(penalties, "_PENALTIES", dict(penalties._PENALTIES))  # keep the registry clean
    penalties.register_penalty("per-dim", lambda means, stds: stds.mean(dim=0))  # [n, d]: forgot to reduce d
    env = make_model_vector_env(4, dataset_id=dataset, model_path=tiny_model, penalty="per-dim")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"penalty 'per-dim' must return a tensor of shape \[4\] \(one value per "
                                         r"env\), got Tensor of shape \(4, 12\)"):
        env.step(np.zeros((4, 3)))


@pytest.mark.parametrize("field, value", [("config", 5), ("state_dict", {}), ("state_dict", None),
                                          ("dataset_id", 3), ("info", "x")])
def test_a_model_file_with_a_damaged_field_is_refused_naming_the_file(tiny_model, tmp_path, field, value):
    blob = torch.load(tiny_model, weights_only=True)
    blob[field] = value
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(ValueError, match="bad.pt is not an eor learned-model file"):
        load_model(bad)


def test_rewards_without_a_penalty_are_not_the_infos_array(dataset, tiny_model):
    env = gym.make_vec("eor/HopperModel-v0", num_envs=4, model_path=tiny_model)
    env.reset(seed=0)
    _, rew, _, _, info = env.step(np.zeros((4, 3)))
    kept = info["unpenalized_reward"].copy()
    rew *= 0.1  # a caller scaling its rewards in place
    np.testing.assert_array_equal(info["unpenalized_reward"], kept)
