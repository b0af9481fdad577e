"""agents.common: ensemble layers, actor, buffers, checkpoints, CSV logging."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from agents.common import (
    CriticEnsemble,
    CSVLogger,
    EnsembleLinear,
    EpochReplayBuffer,
    ReplayBuffer,
    TanhGaussianActor,
    derive_seed,
    load_checkpoint,
    save_checkpoint,
)


def test_ensemble_linear_matches_per_member_linear():
    layer = EnsembleLinear(3, 5, 4)
    x = torch.randn(4, 7, 3)
    y = layer(x)
    assert y.shape == (4, 7, 5)
    for i in range(4):
        torch.testing.assert_close(y[i], x[i] @ layer.weight[i] + layer.bias[i])


def test_ensemble_members_are_initialised_differently():
    layer = EnsembleLinear(3, 5, 2)
    assert not torch.allclose(layer.weight[0], layer.weight[1])


def test_critic_ensemble_shapes_and_shared_vs_per_member_actions():
    critic = CriticEnsemble(2, 2, num_critics=3, hidden=16, layers=2)
    obs, act = torch.randn(8, 2), torch.randn(8, 2)
    q = critic(obs, act)
    assert q.shape == (3, 8)
    torch.testing.assert_close(critic(obs, act.expand(3, -1, -1)), q)
    # per-member actions: member i scores its own actions
    per = torch.randn(3, 8, 2)
    q_per = critic(obs, per)
    for i in range(3):
        torch.testing.assert_close(q_per[i], critic(obs, per[i])[i])
    assert not torch.allclose(q_per[1], critic(obs, per[0])[1])


def test_actor_bounds_and_log_prob_matches_change_of_variables():
    torch.manual_seed(0)
    actor = TanhGaussianActor(2, 2, hidden=16, layers=2, max_action=1.0)
    obs = torch.randn(4096, 2)
    a, logp = actor(obs)
    assert a.shape == (4096, 2) and logp.shape == (4096,)
    assert a.abs().max() <= 1.0 and torch.isfinite(logp).all()
    # Monte Carlo check: E_pi[-log pi] (entropy estimate) equals the closed-form Gaussian entropy plus
    # E[sum log(1 - tanh(u)^2)] -- checked here via the direct formula on one state instead.
    o = obs[:1].expand(4096, -1)
    g = torch.Generator().manual_seed(1)
    a1, lp1 = actor(o, generator=g)
    h = actor.trunk(o[:1])
    mu, std = actor.mu(h), actor.log_std(h).clamp(-5, 2).exp()
    u = torch.atanh(a1.clamp(-1 + 1e-6, 1 - 1e-6))
    ref = torch.distributions.Normal(mu, std).log_prob(u).sum(-1) - torch.log(1 - a1.pow(2) + 1e-12).sum(-1)
    good = a1.abs().max(-1).values < 0.999  # away from float saturation of atanh
    torch.testing.assert_close(lp1[good], ref[good], atol=2e-3, rtol=1e-3)


def test_actor_deterministic_is_tanh_mean():
    actor = TanhGaussianActor(2, 2, hidden=8, layers=1)
    obs = torch.randn(5, 2)
    a, _ = actor(obs, deterministic=True)
    torch.testing.assert_close(a, torch.tanh(actor.mu(actor.trunk(obs))))


def _transitions(n, start=0.0):
    obs = np.arange(n, dtype=np.float32)[:, None].repeat(2, 1) + start
    return obs, np.zeros((n, 2)), np.ones(n), obs + 1, np.zeros(n)


def test_ring_buffer_keeps_newest_and_samples_reproducibly():
    buf = ReplayBuffer(2, 2, capacity=5)
    buf.add(*_transitions(3))
    buf.add(*_transitions(4, start=10))
    assert len(buf) == 5
    assert sorted(buf.arrays()["obs"][:, 0].tolist()) == [2.0, 10.0, 11.0, 12.0, 13.0]
    b1 = buf.sample(7, np.random.default_rng(3))
    b2 = buf.sample(7, np.random.default_rng(3))
    assert set(b1) == {"obs", "act", "rew", "next_obs", "done"}
    assert all(v.dtype == torch.float32 for v in b1.values())
    torch.testing.assert_close(b1["obs"], b2["obs"])


def test_buffer_rejects_bad_shapes_and_unknown_fields():
    buf = ReplayBuffer(2, 2, capacity=5)
    obs, act, rew, nxt, done = _transitions(3)
    with pytest.raises(ValueError, match="act must have shape"):
        buf.add(obs, act[:, :1], rew, nxt, done)
    with pytest.raises(ValueError, match="unknown buffer fields"):
        buf.add(obs, act, rew, nxt, done, bogus=np.zeros(3))
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(2, 2, 0)


def test_epoch_buffer_retains_last_epochs_and_extra_fields():
    buf = EpochReplayBuffer(2, 2, retain_epochs=2, extra_fields={"edge": ((), bool)})
    for e in range(3):
        buf.new_epoch()
        obs, act, rew, nxt, done = _transitions(4, start=100 * e)
        buf.add(obs, act, rew, nxt, done, edge=np.array([e == 2, False, False, False]))
    arr = buf.arrays()
    assert len(buf) == 8
    assert arr["obs"][:, 0].min() == 100.0  # epoch 0 dropped
    assert arr["edge"].sum() == 1
    batch = buf.sample(16, np.random.default_rng(0))
    assert batch["edge"].dtype == torch.bool


def test_epoch_buffer_in_place_patch_persists_across_epochs():
    buf = EpochReplayBuffer(2, 2, retain_epochs=3, extra_fields={"patch_value": ((), np.float32)})
    buf.new_epoch()
    buf.add(*_transitions(3))
    buf.arrays()["patch_value"][:] = 7.0
    buf.new_epoch()
    buf.add(*_transitions(2, start=50))
    assert buf.arrays()["patch_value"].tolist() == [7.0, 7.0, 7.0, 0.0, 0.0]


def test_epoch_buffer_state_roundtrip():
    buf = EpochReplayBuffer(2, 2, retain_epochs=2)
    buf.new_epoch()
    buf.add(*_transitions(3))
    other = EpochReplayBuffer(2, 2, retain_epochs=2)
    other.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(other.arrays()["obs"], buf.arrays()["obs"])


def test_checkpoint_is_atomic_and_roundtrips(tmp_path, monkeypatch):
    path = tmp_path / "ck" / "state.pt"
    save_checkpoint(path, {"a": torch.arange(3), "rng": np.random.default_rng(0).bit_generator.state})
    assert load_checkpoint(path)["a"].tolist() == [0, 1, 2]

    def boom(obj, f, *a, **k):  # a write that dies half way: some bytes reach the file it was given
        if isinstance(f, str | Path):
            f = open(f, "wb")  # noqa: SIM115 (a plain torch.save(obj, path) would truncate the old file)
        f.write(b"PK\x03\x04 half a checkpoint")
        f.flush()
        raise RuntimeError("disk full")

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(RuntimeError):
        save_checkpoint(path, {"a": 1})
    assert load_checkpoint(path)["a"].tolist() == [0, 1, 2]  # old checkpoint intact
    assert [p.name for p in path.parent.iterdir()] == ["state.pt"]  # no temp file left
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    # a damaged file is named (among hundreds of run directories), a checkpoint.pt with the way out
    good = path.read_bytes()
    for name, data in (("checkpoint.pt", good[: len(good) // 2]), ("history.pt", b"garbage")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError, match=f"{name} is damaged and cannot be loaded") as info:
            load_checkpoint(tmp_path / name)
        assert ("--no-resume" in str(info.value)) == (name == "checkpoint.pt")


def test_a_small_checkpoint_cut_short_is_named_as_damaged(tmp_path):
    """A small file cut short (a width-64 policy.pt): torch's zip reader raises OSError EINVAL, damage too."""
    small = tmp_path / "small.pt"
    torch.save({"w": torch.zeros(64, 64)}, small)
    cut = small.read_bytes()
    for keep in (0.3, 0.6, 0.95):
        small.write_bytes(cut[: int(len(cut) * keep)])
        with pytest.raises(ValueError, match="small.pt is damaged and cannot be loaded"):
            load_checkpoint(small)


def test_csv_logger_resume_drops_rows_after_checkpoint(tmp_path):
    log = CSVLogger(tmp_path / "m.csv")
    for e in range(1, 5):
        log.log({"epoch": e, "x": e * 1.5})
    log2 = CSVLogger(tmp_path / "m.csv")
    log2.resume_from(2)
    log2.log({"epoch": 3, "x": 9.0})
    assert [(r["epoch"], r["x"]) for r in log2.rows()] == [("1", "1.5"), ("2", "3.0"), ("3", "9.0")]
    # A metric added later (a run resumed with newer code) becomes a column, empty in the earlier rows.
    log2.log({"epoch": 4, "x": 1.0, "y": 2.0})
    log2.log({"epoch": 5, "x": 0.5})
    rows = CSVLogger(tmp_path / "m.csv").rows()
    assert [(r["epoch"], r["x"], r["y"]) for r in rows] == [("1", "1.5", ""), ("2", "3.0", ""), ("3", "9.0", ""),
                                                            ("4", "1.0", "2.0"), ("5", "0.5", "")]


def test_derive_seed_is_deterministic_and_distinct():
    assert derive_seed(1, "a", 2) == derive_seed(1, "a", 2)
    assert len({derive_seed(1, "a", e) for e in range(100)}) == 100


def test_derive_seed_keeps_numbers_as_their_own_keys():
    """Its documented limits (a string key counts by its first 8 bytes; trailing zero keys drop): callers pass
    an epoch as a key of its own, as the grid world's off-grid last-epoch diagnostics do."""
    from agents.common.seeding import derive_seed

    assert derive_seed(0, "last_epoch_7") == derive_seed(0, "last_epoch_42")  # why numbers go apart
    assert len({derive_seed(0, "last_epoch", e) for e in (7, 42, 43)}) == 3
    assert derive_seed(0, "rollouts", 1) != derive_seed(1, "rollouts", 1)
