"""scripts/diversity_gradients.py: the two parts of the critic's gradient, measured beside training without
changing it, and the norms it reports are those of the loss's own terms."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import torch

from agents.gridworld import GridRunSpec

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "diversity_gradients.py"
spec_ = importlib.util.spec_from_file_location("diversity_gradients", SCRIPT)
dg = importlib.util.module_from_spec(spec_)
spec_.loader.exec_module(dg)

TINY = GridRunSpec(agent="ravl", k=10, num_critics=3, eta=0.01, alpha=0.1, epochs=2, updates_per_epoch=4,
                   num_rollouts=300, seed=3)


def _params(agent) -> list[torch.Tensor]:
    return [p.detach().clone() for p in agent.critic.parameters()]


def test_measuring_leaves_training_unchanged_and_reports_every_n_updates():
    lines: list[str] = []
    measured = dg.train(TINY, every=3, report=lines.append)
    plain = dg.train(TINY, every=10**9, report=lambda line: None)  # only update 0 is measured
    assert all(torch.equal(a, b) for a, b in zip(_params(measured), _params(plain), strict=True))
    assert [line.split(":")[0] for line in lines] == [f"update {u:>6}" for u in (0, 3, 6)]
    assert "eta |grad div| / |grad TD|" in lines[0]


def test_the_parts_are_the_norms_of_the_td_and_diversity_terms():
    """The loss's gradient at eta minus the one at eta = 0 is eta grad div; at eta = 0 it is grad TD alone."""
    agent = dg.train(TINY, every=10**9, report=lambda line: None)
    g = torch.Generator().manual_seed(0)
    batch = {"obs": torch.randn(16, 2, generator=g), "act": torch.rand(16, 2, generator=g) * 2 - 1}
    target = torch.rand(16, generator=g)
    m = dg.gradient_parts(agent, batch, target)

    def loss_grad(eta: float) -> torch.Tensor:
        agent.config = replace(agent.config, eta=eta)
        td, div, _ = agent._critic_loss_autograd(batch, target)
        assert abs(float(td.detach()) - m["td"]) < 1e-6 and (eta == 0 or abs(float(div.detach()) - m["div"]) < 1e-6)
        return torch.cat([p.grad.flatten() for p in agent.critic.parameters()])

    with_term, without = loss_grad(TINY.eta), loss_grad(0.0)
    assert abs(float(without.norm()) - m["grad_td"]) < 1e-5 * m["grad_td"]
    assert abs(float((with_term - without).norm()) - TINY.eta * m["grad_div"]) < 1e-4 * TINY.eta * m["grad_div"]
