"""Behaviour policies: the shipped actor file acts as agents.sac.SAC does; online SAC resumes exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.online import OnlineConfig, OnlineRun, actor_policy_file, train_online
from agents.sac import SAC, SACConfig
from eor_envs.data.policies import ActorPolicy, load_actor_file


@pytest.fixture
def actor_file(tmp_path):
    sac = SAC(SACConfig(obs_dim=11, act_dim=3, layers=2), seed=4)
    path = tmp_path / "actor.pt"
    torch.save(actor_policy_file(sac, OnlineConfig(task="hopper"), step=5000), path)
    return sac, path


def test_actor_file_reproduces_the_sac_policy(actor_file):
    sac, path = actor_file
    obs = np.random.default_rng(0).normal(size=(32, 11))
    det = ActorPolicy(path, stochastic=False).sample(obs, [])
    np.testing.assert_allclose(det, sac.act(obs, deterministic=True), atol=1e-6)
    rngs = [np.random.default_rng(i) for i in range(32)]
    sto = ActorPolicy(path).sample(obs, rngs)
    assert sto.shape == (32, 3) and np.all(np.abs(sto) <= 1) and not np.allclose(sto, det)
    again = ActorPolicy(path).sample(obs, [np.random.default_rng(i) for i in range(32)])
    np.testing.assert_array_equal(sto, again)  # noise comes from the per-episode generators only


def test_bad_policy_files_are_rejected(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_actor_file(tmp_path / "missing.pt")
    torch.save({"format": "something-else"}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="eor-actor-v1"):
        load_actor_file(tmp_path / "bad.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="garbage.pt is not a readable eor-actor-v1 policy file"):
        load_actor_file(tmp_path / "garbage.pt")


def test_a_trained_runs_policy_file_loads_without_a_training_step(tmp_path):
    """`eor train` and the grid-world runs write policy.pt by SAC.policy_file with an epoch, not a step."""
    sac = SAC(SACConfig(obs_dim=2, act_dim=2, layers=2), seed=1)
    torch.save(sac.policy_file(gym_id="eor/GridWorld-v0", epoch=3), tmp_path / "policy.pt")
    pi = ActorPolicy(tmp_path / "policy.pt", stochastic=False)
    assert pi.step is None
    obs = np.zeros((4, 2))
    np.testing.assert_allclose(pi.sample(obs, []), sac.act(obs, deterministic=True), atol=1e-6)


def test_online_run_resumes_bit_identically(tmp_path):
    cfg = OnlineConfig(task="hopper", total_steps=300, warmup_steps=150, checkpoint_every=150, eval_episodes=1,
                       batch_size=32, hidden=32)
    train_online(cfg, tmp_path / "a", tmp_path / "pa")
    OnlineRun(cfg, tmp_path / "b", tmp_path / "pb").train_interval()  # "killed" after the first interval
    # The checkpoint is really read: a run that ignored it would start at step 0 and, with the same seeds,
    # still end bit-identical to the uninterrupted one (so the final weights alone cannot tell).
    assert OnlineRun(cfg, tmp_path / "b", tmp_path / "pb").step == 150
    resumed = train_online(cfg, tmp_path / "b", tmp_path / "pb")
    assert resumed.step == 300
    a = load_actor_file(tmp_path / "pa" / "hopper" / "actor_0000300.pt")["actor"]
    b = load_actor_file(tmp_path / "pb" / "hopper" / "actor_0000300.pt")["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="different config"):  # another batch size
        OnlineRun(OnlineConfig(task="hopper", total_steps=300, warmup_steps=150, checkpoint_every=150,
                               eval_episodes=1, batch_size=64, hidden=32), tmp_path / "b", tmp_path / "pb")
    # Extending a finished run equals running with the larger budget from the start.
    longer = OnlineConfig(task="hopper", total_steps=450, warmup_steps=150, checkpoint_every=150, eval_episodes=1,
                          batch_size=32, hidden=32)
    assert train_online(longer, tmp_path / "b", tmp_path / "pb").step == 450
    train_online(longer, tmp_path / "c", tmp_path / "pc")
    b = load_actor_file(tmp_path / "pb" / "hopper" / "actor_0000450.pt")["actor"]
    c = load_actor_file(tmp_path / "pc" / "hopper" / "actor_0000450.pt")["actor"]
    assert all(torch.equal(b[k], c[k]) for k in b)


def test_online_config_validation():
    with pytest.raises(ValueError, match="unknown task"):
        OnlineConfig(task="ant")
    with pytest.raises(ValueError, match="multiples"):
        OnlineConfig(task="hopper", total_steps=1000, checkpoint_every=300)
