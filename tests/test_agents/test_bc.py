"""Behaviour cloning: it recovers a known policy, its file is the one `eor evaluate` loads, and the
offline loop (MBPO with env=None) trains it reproducibly."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.bc import BC, BCConfig
from agents.common.checkpoint import save_checkpoint
from agents.mbpo import MBPO, MBPOConfig
from eor_envs.evaluation import load_agent_checkpoint

torch.set_num_threads(1)


def _expert_data(n=4000, seed=0):
    """Transitions of the known policy a = tanh(W s) (rewards and next states do not matter to BC)."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 4)).astype(np.float32)
    w = np.array([[0.8, -0.5], [0.3, 0.9], [-0.6, 0.2], [0.1, -0.4]], dtype=np.float32)
    act = np.tanh(obs @ w).astype(np.float32)
    return {"obs": obs, "act": act, "rew": np.zeros(n, np.float32), "next_obs": obs,
            "done": np.zeros(n, np.float32)}, w


def test_bc_recovers_the_behaviour_policy():
    data, w = _expert_data()
    agent = BC(BCConfig(obs_dim=4, act_dim=2), seed=0)
    trainer = MBPO(agent, None, MBPOConfig(epochs=4, updates_per_epoch=250, real_ratio=1.0), offline=data)
    rows = trainer.run()
    assert rows[-1]["bc_loss"] < 0.1 * rows[0]["bc_loss"]
    test = np.random.default_rng(1).normal(size=(500, 4)).astype(np.float32)
    err = np.abs(agent.act(test) - np.tanh(test @ w)).mean()
    assert err < 0.05, err
    assert agent.act(test[0]).shape == (2,)


def test_bc_policy_file_loads_in_eor_evaluate(tmp_path):
    data, _ = _expert_data(500)
    agent = BC(BCConfig(obs_dim=4, act_dim=2), seed=3)
    MBPO(agent, None, MBPOConfig(epochs=1, updates_per_epoch=20, real_ratio=1.0), offline=data).run()
    save_checkpoint(tmp_path / "policy.pt", agent.policy_file(algo="bc"))
    policy = load_agent_checkpoint(tmp_path / "policy.pt")
    obs = data["obs"][:7]
    np.testing.assert_allclose(policy(obs), agent.act(obs), rtol=0, atol=1e-6)


def test_offline_loop_resumes_identically(tmp_path):
    data, _ = _expert_data(1000)
    cfg = MBPOConfig(epochs=4, updates_per_epoch=30, real_ratio=1.0, checkpoint_every=2)
    full = MBPO(BC(BCConfig(obs_dim=4, act_dim=2), seed=1), None, cfg, seed=1, offline=data).run(tmp_path / "a")
    MBPO(BC(BCConfig(obs_dim=4, act_dim=2), seed=1), None, MBPOConfig(**{**cfg.__dict__, "epochs": 2}), seed=1,
         offline=data).run(tmp_path / "b")
    rest = MBPO(BC(BCConfig(obs_dim=4, act_dim=2), seed=1), None, cfg, seed=1, offline=data).run(tmp_path / "b")
    assert [r["bc_loss"] for r in rest] == [r["bc_loss"] for r in full[2:]]


def test_offline_loop_without_env_needs_data_and_ratio_one():
    data, _ = _expert_data(100)
    agent = BC(BCConfig(obs_dim=4, act_dim=2))
    with pytest.raises(ValueError, match="real_ratio=1"):
        MBPO(agent, None, MBPOConfig(real_ratio=0.5), offline=data)
    with pytest.raises(ValueError, match="offline data"):
        MBPO(agent, None, MBPOConfig(real_ratio=1.0))
    with pytest.raises(ValueError, match="invalid BCConfig"):
        BCConfig(obs_dim=4, act_dim=2, lr=0.0)


@pytest.mark.parametrize("device, message", [("foo", "device must be a torch device such as 'cpu' or 'cuda'"),
                                             ("cuda", "sees no CUDA device.*use --device cpu")])
def test_bc_refuses_a_device_this_torch_cannot_use(device, message):
    if device == "cuda" and torch.cuda.is_available():
        pytest.skip("this torch sees a CUDA device")
    with pytest.raises(ValueError, match=message):  # at the config, as SAC's, not an AssertionError in .to()
        BCConfig(obs_dim=4, act_dim=2, device=device)
