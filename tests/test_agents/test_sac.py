"""agents.sac: shapes, finite losses, the min-over-ensemble target, the diversity term, seeding,
state round trips, the value patch, and a tiny learning problem."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch

from agents.sac import SAC, SACConfig, diversity_term


def _batch(n=64, seed=0, obs_dim=2, act_dim=2):
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(n, obs_dim, generator=g), "act": torch.rand(n, act_dim, generator=g) * 2 - 1,
            "rew": torch.rand(n, generator=g), "next_obs": torch.randn(n, obs_dim, generator=g),
            "done": (torch.rand(n, generator=g) < 0.1).float()}


def _cfg(**kw):
    return SACConfig(obs_dim=2, act_dim=2, hidden=32, layers=2, batch_size=64, **kw)


@pytest.mark.parametrize("n,eta", [(2, 0.0), (5, 1.0)])
def test_update_returns_finite_metrics_and_act_shapes(n, eta):
    agent = SAC(_cfg(num_critics=n, eta=eta), seed=0)
    m = agent.update(_batch())
    assert all(np.isfinite(v) for v in m.values())
    assert {"critic_loss", "actor_loss", "alpha", "q_mean", "diversity", "entropy"} <= set(m)
    assert agent.act(np.zeros((7, 2))).shape == (7, 2)
    assert agent.act(np.zeros(2)).shape == (2,)
    assert np.abs(agent.act(np.zeros((100, 2)), deterministic=False)).max() <= 1.0
    assert agent.q_values(np.zeros((3, 2)), np.zeros((3, 2))).shape == (n, 3)
    a, logp = agent.sample_with_log_prob(np.zeros((5, 2)))
    assert a.shape == (5, 2) and logp.shape == (5,) and np.isfinite(logp).all()


def test_config_validation():
    with pytest.raises(ValueError, match="num_critics"):
        _cfg(num_critics=1, eta=1.0)
    with pytest.raises(ValueError, match="eta"):
        _cfg(eta=-1.0)
    assert _cfg().entropy_target == -2.0
    if not torch.cuda.is_available():  # a CPU torch: refused at the config, not by an AssertionError in .to()
        with pytest.raises(ValueError, match="sees no CUDA device.*use --device cpu"):
            _cfg(device="cuda")
    assert dataclasses.is_dataclass(SACConfig) and SACConfig.__dataclass_params__.frozen


def test_fixed_alpha_stays_fixed_and_auto_alpha_moves():
    fixed = SAC(_cfg(init_alpha=0.1, auto_alpha=False), seed=0)
    auto = SAC(_cfg(init_alpha=0.1), seed=0)
    for i in range(5):
        mf, ma = fixed.update(_batch(seed=i)), auto.update(_batch(seed=i))
    assert mf["alpha"] == pytest.approx(0.1, rel=1e-6)
    assert ma["alpha"] != pytest.approx(0.1, rel=1e-4)
    with pytest.raises(ValueError, match="init_alpha"):
        _cfg(init_alpha=0.0)


def test_target_is_min_over_ensemble_minus_entropy():
    agent = SAC(_cfg(num_critics=4), seed=1)
    batch = _batch()
    gen_state = agent.generator.get_state()
    y = agent.critic_target(batch)
    agent.generator.set_state(gen_state)  # replay the same a' ~ pi(.|s')
    with torch.no_grad():
        a2, logp = agent.actor(batch["next_obs"], generator=agent.generator)
        qs = torch.stack([agent.target_critic(batch["next_obs"], a2)[i] for i in range(4)])
        ref = batch["rew"] + 0.99 * (1 - batch["done"]) * (qs.min(0).values - agent.alpha * logp)
    torch.testing.assert_close(y, ref)
    assert not torch.allclose(qs.min(0).values, qs.mean(0))  # the min is not trivially the mean


def test_patch_replaces_target_exactly_where_masked():
    agent = SAC(_cfg(), seed=2)
    batch = _batch()
    mask = torch.zeros(64, dtype=torch.bool)
    mask[::5] = True
    patched = {**batch, "patch_mask": mask, "patch_value": torch.full((64,), 42.0)}
    state = agent.generator.get_state()
    y0 = agent.critic_target(batch)
    agent.generator.set_state(state)
    y1 = agent.critic_target(patched)
    torch.testing.assert_close(y1[~mask], y0[~mask])
    torch.testing.assert_close(y1[mask], batch["rew"][mask] + 0.99 * (1 - batch["done"][mask]) * 42.0)


def test_diversity_term_equals_brute_force_pairwise_autograd():
    agent = SAC(_cfg(num_critics=4, eta=1.0), seed=3)
    batch = _batch(n=16)
    n = 4
    # Batched: each member's gradient w.r.t. its own action copy.
    act = batch["act"].unsqueeze(0).expand(n, -1, -1).clone().requires_grad_(True)
    grads, = torch.autograd.grad(agent.critic(batch["obs"], act).sum(), act)
    fast = diversity_term(grads)
    # Brute force: per member, per sample, autograd of the scalar Q_i(s_b, a_b), then all ordered pairs.
    total = 0.0
    for b in range(16):
        gs = []
        for i in range(n):
            a = batch["act"][b:b + 1].clone().requires_grad_(True)
            qi = agent.critic(batch["obs"][b:b + 1], a)[i].sum()
            gs.append(torch.autograd.grad(qi, a)[0][0])
        total += sum(torch.nn.functional.cosine_similarity(gs[i], gs[j], dim=0)
                     for i in range(n) for j in range(n) if i != j)
    brute = torch.as_tensor(total / 16 / (n - 1), dtype=fast.dtype)
    torch.testing.assert_close(fast, brute, atol=1e-5, rtol=1e-5)
    assert -n / (n - 1) <= float(fast) <= n  # cos sums lie between the 2-D floor and N


def test_diversity_gradient_flows_to_critic_and_reduces_similarity():
    torch.manual_seed(0)
    agent = SAC(_cfg(num_critics=3, eta=10.0), seed=4)
    batch = _batch()
    first = agent.update(batch)["diversity"]
    for _ in range(200):
        last = agent.update(batch)["diversity"]
    assert last < first


def test_same_seed_identical_metrics_different_seed_differs():
    def run(seed):
        agent = SAC(_cfg(num_critics=3, eta=0.5), seed=seed)
        return [agent.update(_batch(seed=i)) for i in range(5)]
    assert run(7) == run(7)
    assert run(7) != run(8)


def test_state_dict_roundtrip_continues_identically():
    a = SAC(_cfg(), seed=5)
    for i in range(3):
        a.update(_batch(seed=i))
    b = SAC(_cfg(), seed=99)
    b.load_state_dict(a.state_dict())
    assert a.update(_batch(seed=10)) == b.update(_batch(seed=10))
    obs = np.ones((4, 2))
    np.testing.assert_array_equal(a.act(obs, deterministic=False), b.act(obs, deterministic=False))


def test_learns_a_one_step_bandit():
    """Reward -|a - 0.5|^2 in a one-step problem (done=1): the mean action should approach 0.5."""
    torch.manual_seed(0)
    agent = SAC(SACConfig(obs_dim=1, act_dim=1, hidden=32, layers=2, lr=3e-3), seed=0)
    g = torch.Generator().manual_seed(0)
    for _ in range(400):
        act = torch.rand(128, 1, generator=g) * 2 - 1
        batch = {"obs": torch.zeros(128, 1), "act": act, "rew": -((act[:, 0] - 0.5) ** 2),
                 "next_obs": torch.zeros(128, 1), "done": torch.ones(128)}
        agent.update(batch)
    assert abs(float(agent.act(np.zeros((1, 1)))[0, 0]) - 0.5) < 0.15


@pytest.mark.parametrize("native", [False, True])
def test_bf16_on_a_cpu_without_native_bf16_warns(monkeypatch, native):
    import eor_envs.hardware

    monkeypatch.setattr(eor_envs.hardware, "cpu_has_native_bf16", lambda: native)
    cfg = SACConfig(obs_dim=2, act_dim=2, hidden=8, layers=1, autocast_bf16=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SAC(cfg, seed=0)
    slow = [w for w in caught if issubclass(w.category, RuntimeWarning) and "without native bf16" in str(w.message)]
    assert len(slow) == (0 if native else 1)


def test_a_state_saved_on_another_device_type_loads_deterministically():
    # A CUDA generator's state is 16 bytes (Philox seed and offset), a CPU one's 5,056: a checkpoint of a
    # `--device cuda` run must still load on a CPU (probes, evaluation, resuming elsewhere).
    a = SAC(_cfg(), seed=5)
    a.update(_batch())
    state = a.state_dict()
    state["generator"] = torch.arange(16, dtype=torch.uint8)  # what a CUDA generator's get_state() looks like
    b, c = SAC(_cfg(), seed=1), SAC(_cfg(), seed=2)
    for agent in (b, c):
        with pytest.warns(UserWarning, match=r"another device type's \(16 bytes, cpu needs 5056\)"):
            agent.load_state_dict(state)
    obs = np.zeros((4, 2))
    np.testing.assert_array_equal(b.act(obs, deterministic=False), c.act(obs, deterministic=False))
    np.testing.assert_array_equal(b.act(obs), a.act(obs))  # the weights came across
    import warnings
    with warnings.catch_warnings():  # loaded for inspection (probes): nothing to continue, no warning
        warnings.simplefilter("error")
        SAC.from_state_dict(state)


def test_alpha_first_runs_corl_order_and_differs_from_sac_order():
    """update_order="alpha-first" is CORL's EDAC step: alpha, then the actor (with the new alpha), then the critic
    (its target from the new actor). The same steps called by hand in that order give the same networks; SAC's
    order from the same start gives others."""
    import copy

    batch = _batch()
    agent = SAC(_cfg(num_critics=3, eta=1.0, update_order="alpha-first"), seed=0)
    by_hand, sac_order = copy.deepcopy(agent), copy.deepcopy(agent)
    agent.update(batch)
    act, logp = by_hand.policy_sample(batch["obs"])
    alpha_before = float(by_hand.alpha.detach())
    by_hand.alpha_step(logp.detach().float())
    assert float(by_hand.alpha.detach()) != alpha_before  # the actor below sees this step's alpha
    by_hand.actor_step(batch["obs"], act, logp)
    by_hand.critic_step(batch)
    sac_order.critic_step(batch)
    act, logp = sac_order.policy_sample(batch["obs"])
    sac_order.actor_step(batch["obs"], act, logp)
    sac_order.alpha_step(logp.detach().float())
    for name, p in agent.critic.state_dict().items():
        torch.testing.assert_close(p, by_hand.critic.state_dict()[name], rtol=0, atol=0)
    torch.testing.assert_close(agent.log_alpha, by_hand.log_alpha, rtol=0, atol=0)
    assert not all(torch.equal(p, sac_order.critic.state_dict()[n]) for n, p in agent.critic.state_dict().items())
    with pytest.raises(ValueError, match="update_order must be one of"):
        _cfg(update_order="actor-first")


def test_corl_init_starts_from_a_zero_mean_unit_std_policy_and_0_1_hidden_biases():
    corl, plain = SAC(_cfg(num_critics=3, corl_init=True), seed=0), SAC(_cfg(num_critics=3), seed=0)
    obs = torch.randn(500, 2, generator=torch.Generator().manual_seed(1))
    for agent, close in ((corl, True), (plain, False)):
        h = agent.actor.trunk(obs)
        mu, log_std = agent.actor.mu(h), agent.actor.log_std(h)
        assert (mu.abs().max() < 0.01 and log_std.abs().max() < 0.01) == close
        hidden_biases = [m.bias for m in agent.critic.net[:-1:2]] + [m.bias for m in agent.actor.trunk[::2]]
        assert all(torch.all(b == 0.1) for b in hidden_biases) == close
        assert agent.critic.net[-1].weight.abs().max() <= 3e-3  # CORL's critic head: in both
