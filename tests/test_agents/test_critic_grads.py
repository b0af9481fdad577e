"""agents.common.critic_grads: the hand-derived critic-loss gradient and the min critic's action gradient equal
autograd's (float64, to rounding), and SAC with `manual_critic_grad` follows the autograd SAC update for update."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.common.critic_grads import critic_loss_backward, min_critic_action_grad
from agents.common.networks import CriticEnsemble
from agents.sac import SAC, SACConfig, diversity_term


def _inputs(n=48, obs_dim=5, act_dim=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(n, obs_dim, generator=g, dtype=torch.float64),
            torch.rand(n, act_dim, generator=g, dtype=torch.float64) * 2 - 1,
            torch.randn(n, generator=g, dtype=torch.float64))


@pytest.mark.parametrize("layers", [1, 2, 3])
@pytest.mark.parametrize("eta", [0.0, 0.7])
def test_critic_loss_gradient_equals_autograd(layers, eta):
    torch.manual_seed(layers)
    critic = CriticEnsemble(5, 3, 4, hidden=16, layers=layers).double()
    obs, act, target = _inputs()
    a = act.unsqueeze(0).expand(4, -1, -1).clone().requires_grad_(True)
    q = critic(obs, a)
    grads, = torch.autograd.grad(q.sum(), a, create_graph=True)
    div = diversity_term(grads)
    (((q - target) ** 2).mean(dim=1).sum() + eta * div).backward()
    want = {name: p.grad.clone() for name, p in critic.named_parameters()}
    critic.zero_grad(set_to_none=True)

    q2, td, div2 = critic_loss_backward(critic, obs, act, target, eta, diversity_term)
    torch.testing.assert_close(q2, q.detach(), rtol=1e-13, atol=1e-13)
    assert float(td) == pytest.approx(float(((q.detach() - target) ** 2).mean(dim=1).sum()), rel=1e-13)
    assert float(div2) == pytest.approx(float(div.detach()), rel=1e-12)
    for name, p in critic.named_parameters():
        torch.testing.assert_close(p.grad, want[name], rtol=1e-10, atol=1e-13, msg=name)


@pytest.mark.parametrize("layers", [1, 3])
def test_min_critic_action_gradient_equals_autograd(layers):
    torch.manual_seed(layers)
    critic = CriticEnsemble(5, 3, 6, hidden=16, layers=layers).double()
    obs, act, _ = _inputs(n=200)
    act.requires_grad_(True)
    q_min = critic(obs, act).min(dim=0).values
    want, = torch.autograd.grad(q_min.sum(), act)
    got_q, got = min_critic_action_grad(critic, obs, act.detach())
    torch.testing.assert_close(got_q, q_min.detach(), rtol=0, atol=0)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n,eta", [(2, 0.0), (5, 1.0)])
def test_sac_with_the_manual_gradient_follows_the_autograd_update(n, eta):
    cfg = SACConfig(obs_dim=3, act_dim=2, num_critics=n, eta=eta, hidden=32, layers=3, batch_size=64)
    plain, manual = SAC(cfg, seed=0), SAC(SACConfig(**{**cfg.__dict__, "manual_critic_grad": True}), seed=0)
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        batch = {"obs": torch.randn(64, 3, generator=g), "act": torch.rand(64, 2, generator=g) * 2 - 1,
                 "rew": torch.rand(64, generator=g), "next_obs": torch.randn(64, 3, generator=g),
                 "done": torch.zeros(64)}
        mp, mm = plain.update(batch), manual.update(batch)
        assert mm.keys() == mp.keys()
        for key in mp:  # fp32: the two differ in summation order only
            assert mm[key] == pytest.approx(mp[key], rel=1e-4, abs=1e-5), key
    for (name, p), q in zip(plain.critic.named_parameters(), manual.critic.parameters(), strict=True):
        torch.testing.assert_close(q, p, rtol=1e-4, atol=1e-5, msg=name)
    for p, q in zip(plain.actor.parameters(), manual.actor.parameters(), strict=True):
        torch.testing.assert_close(q, p, rtol=1e-4, atol=1e-5)
    assert np.allclose(manual.act(np.zeros((4, 3))), plain.act(np.zeros((4, 3))), atol=1e-5)


def test_manual_gradient_refuses_bf16():
    with pytest.raises(ValueError, match="manual_critic_grad.*autocast_bf16"):
        SACConfig(obs_dim=2, act_dim=2, manual_critic_grad=True, autocast_bf16=True)
