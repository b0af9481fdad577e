"""How strongly the EDAC diversity term pulls on the critic next to the TD loss, early in a grid-world run.

The term is a mean cosine between the members' action-gradients grad_a Q_j. A cosine does not depend on the
gradients' length, so its gradient with respect to the critic's weights grows as 1/|grad_a Q|: where Q hardly
depends on the action (the grid world's start, rewards <= 1 and ~0 near mu0), a small eta pulls as hard as the
TD loss. This trains one study setting (`GridRunSpec` as `eor reproduce gridworld` builds it) and, every
`--every` updates, prints the norms of the two parts of the critic's gradient, |grad TD| and eta |grad div|,
computed separately on that update's batch (the training itself is unchanged), with the mean |grad_a Q_j|.

    python scripts/diversity_gradients.py --eta 0.001 --seed 1 --epochs 3          # ~1.5 min on one core
    python scripts/diversity_gradients.py --eta 0.001 --critics 10 --alpha 0.1 --k 10 ...

Results are quoted in docs/gridworld_study.md (section alpha-eta).
"""

from __future__ import annotations

import argparse

import torch

from agents.common.seeding import limit_threads, seed_everything
from agents.gridworld import GridRunSpec, make_env, sac_config_for
from agents.mbpo import MBPO
from agents.sac import SAC, critic_action_gradients, diversity_term
from eor_envs.cli import count, nonnegative, seed


def gradient_parts(agent: SAC, batch: dict, target: torch.Tensor) -> dict[str, float]:
    """|grad TD|, |grad div| (unweighted) over the critic's weights, and the mean |grad_a Q_j|, on one batch."""
    params = list(agent.critic.parameters())
    q, grads = critic_action_gradients(agent.critic, batch["obs"], batch["act"], create_graph=True)
    div = diversity_term(grads.float())
    td = ((q - target.unsqueeze(0)) ** 2).mean(dim=1).sum()  # SAC's TD loss (a test checks the two agree)
    g_td = torch.autograd.grad(td, params, retain_graph=True)
    g_div = torch.autograd.grad(div, params, allow_unused=True)
    norm = lambda gs: float(torch.sqrt(sum((g.detach() ** 2).sum() for g in gs if g is not None)))  # noqa: E731
    return {"td": float(td.detach()), "div": float(div.detach()), "grad_td": norm(g_td), "grad_div": norm(g_div),
            "grad_a": float(grads.detach().norm(dim=-1).mean())}


def train(spec: GridRunSpec, every: int, report=print) -> SAC:
    """Train `spec` as `run_gridworld` would (no diagnostics, nothing written) and `report` the gradient parts
    every `every` updates, measured beside each update's own loss and step; returns the trained agent."""
    seed_everything(spec.seed)
    agent = SAC(sac_config_for(spec, "cpu"), seed=spec.seed)
    trainer = MBPO(agent, make_env(spec), spec.mbpo_config(), seed=spec.seed, batch_size=spec.batch_size)
    train_loss, updates = agent._critic_loss_autograd, [0]

    def measured(batch, target):  # the same loss and step as always; the measurement is on the side
        if updates[0] % every == 0:
            m = gradient_parts(agent, batch, target)
            report(f"update {updates[0]:>6}: TD {m['td']:.2e}  div {m['div']:+.3f}  |grad TD| {m['grad_td']:.2e}  "
                   f"|grad div| {m['grad_div']:.2e}  eta |grad div| / |grad TD| "
                   f"{spec.eta * m['grad_div'] / m['grad_td']:.2f}  mean |grad_a Q| {m['grad_a']:.3f}")
        updates[0] += 1
        return train_loss(batch, target)

    agent._critic_loss_autograd = measured
    for _ in range(spec.epochs):
        trainer.train_epoch()
    return agent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--eta", type=nonnegative, default=0.001)
    p.add_argument("--critics", type=count(2), default=10, help="ensemble size (>= 2: the term compares members)")
    p.add_argument("--alpha", type=nonnegative, default=0.1, help="fixed temperature (the alpha-eta group's 0.1)")
    p.add_argument("--k", type=count(), default=10)
    p.add_argument("--seed", type=seed(), default=0)
    p.add_argument("--epochs", type=count(), default=3)
    p.add_argument("--updates", type=count(), default=1000, help="updates per epoch")
    p.add_argument("--rollouts", type=count(), default=50_000, help="rollouts per epoch")
    p.add_argument("--every", type=count(), default=500, help="measure every this many updates")
    args = p.parse_args(argv)
    limit_threads(1)
    spec = GridRunSpec(agent="ravl", k=args.k, num_critics=args.critics, eta=args.eta, alpha=args.alpha,
                       seed=args.seed, epochs=args.epochs, updates_per_epoch=args.updates,
                       num_rollouts=args.rollouts)
    print(f"{spec.label} alpha {args.alpha}, seed {args.seed}: {args.epochs} epochs x {args.updates} updates")
    train(spec, args.every, report=lambda line: print(line, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
