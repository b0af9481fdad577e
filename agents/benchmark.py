"""Speed of the full SAC/EDAC update (critic + actor + alpha + target), in updates/s and achieved
GFLOP/s against the fp32 matmul peak measured in the same process.

FLOPs are counted, not estimated: torch's profiler (`with_flops=True`) records the FLOPs of the
matmul-type ops of one real update (forward, backward and, with eta > 0, the double backward of the
diversity term; FlopCounterMode cannot follow `autograd.grad(create_graph=True)`, the profiler can;
both agree on the update without the diversity term: 1.118 GFLOP for N = 2, docs/agents.md).
`python -m agents.benchmark` prints the table for N = 2, 10, 50 with and without the diversity term
(3 x 256, batch 256, as CORL's EDAC); tests/benchmarks/test_agent_updates.py times
the same updates with pytest-benchmark. The target is stated against the burst peak; the sustained
matmul rate over the same seconds is printed beside it, since a shared VM rarely keeps its burst up.
`python -m agents.benchmark --corl PATH/TO/CORL/algorithms/offline/edac.py` times CORL's EDAC update beside
ours (CORL is not a dependency: point at a checkout of github.com/corl-team/CORL). `--manual-grad` times
`SACConfig(manual_critic_grad=True)` (the hand-derived gradients of agents/common/critic_grads.py); with
`--corl` it adds that update as a third contender in the same alternating rounds.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path
from unittest import mock

import torch
from torch.profiler import ProfilerActivity, profile

from .sac import SAC, SACConfig


def make_agent_and_batch(num_critics: int, eta: float, obs_dim: int = 17, act_dim: int = 6, hidden: int = 256,
                         layers: int = 3, batch_size: int = 256, device: str = "cpu", bf16: bool = False,
                         manual_grad: bool = False):
    cfg = SACConfig(obs_dim=obs_dim, act_dim=act_dim, num_critics=num_critics, eta=eta, hidden=hidden,
                    layers=layers, batch_size=batch_size, device=device, autocast_bf16=bf16,
                    manual_critic_grad=manual_grad)
    return SAC(cfg, seed=0), make_batch(obs_dim, act_dim, batch_size, device)


def make_batch(obs_dim: int = 17, act_dim: int = 6, batch_size: int = 256, device: str = "cpu") -> dict:
    """A fixed random batch (seed 0): the values do not change the cost of an update."""
    g = torch.Generator().manual_seed(0)
    batch = {"obs": torch.randn(batch_size, obs_dim, generator=g), "act": torch.rand(batch_size, act_dim, generator=g),
             "rew": torch.rand(batch_size, generator=g), "next_obs": torch.randn(batch_size, obs_dim, generator=g),
             "done": torch.zeros(batch_size)}
    return {k: v.to(device) for k, v in batch.items()}


# CORL's edac.py imports these at module level for its training script only; the update never touches them.
_CORL_TRAINING_IMPORTS = ("d4rl", "gym", "pyrallis", "wandb")


def load_corl_edac(path: str | Path):
    """CORL's `algorithms/offline/edac.py` (github.com/corl-team/CORL, not a dependency and not copied here)
    imported from `path` with its training-only imports stubbed, so its `EDAC.update` can be timed beside ours."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"CORL edac.py not found at {path} (set EOR_CORL_EDAC / --corl to the file)")
    stubs = {name: mock.MagicMock(name=name) for name in _CORL_TRAINING_IMPORTS}
    spec = importlib.util.spec_from_file_location("corl_edac", path)
    module = importlib.util.module_from_spec(spec)
    with mock.patch.dict(sys.modules, stubs):
        spec.loader.exec_module(module)
    for name in ("Actor", "VectorizedCritic", "EDAC"):
        if not hasattr(module, name):
            raise AttributeError(f"{path} has no {name}: not CORL's edac.py?")
    return module


def make_corl_agent_and_batch(corl, num_critics: int, eta: float, obs_dim: int = 17, act_dim: int = 6,
                              hidden: int = 256, batch_size: int = 256):
    """CORL's EDAC as its `train` builds it (Adam, lr 3e-4, 3 hidden layers) and a batch in its list layout."""
    torch.manual_seed(0)
    actor = corl.Actor(obs_dim, act_dim, hidden)
    critic = corl.VectorizedCritic(obs_dim, act_dim, hidden, num_critics)
    trainer = corl.EDAC(actor, torch.optim.Adam(actor.parameters(), lr=3e-4), critic,
                        torch.optim.Adam(critic.parameters(), lr=3e-4), eta=eta)
    b = make_batch(obs_dim, act_dim, batch_size)  # the same batch as ours, in CORL's list layout
    batch = [b["obs"], b["act"], b["rew"][:, None], b["next_obs"], b["done"][:, None]]
    return trainer, batch


def update_flops(agent: SAC, batch) -> int:
    acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if agent.device.type == "cuda" else [])
    with profile(activities=acts, with_flops=True) as prof:
        agent.update(batch)
    return int(sum(e.flops for e in prof.key_averages() if e.flops))


def matmul_peak_gflops(n: int = 1024, repeats: int = 5, device: str = "cpu") -> float:
    """Best-of-`repeats` fp32 GFLOP/s of an n x n matmul (the reference peak)."""
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        if device != "cpu":
            torch.cuda.synchronize()
        t = time.perf_counter()
        torch.mm(a, b)
        if device != "cpu":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best / 1e9


def matmul_sustained_gflops(n: int = 1024, seconds: float = 2.0, device: str = "cpu") -> float:
    """fp32 GFLOP/s of back-to-back n x n matmuls for `seconds`: what the machine keeps up over as long as an
    update timing runs. On a shared VM it can be well below the best-of-`repeats` burst of
    `matmul_peak_gflops` (measured here: 95 vs 104 quiet, 63 vs 107 with other processes running)."""
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    torch.mm(a, b)
    count, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        torch.mm(a, b)
        count += 1
    if device != "cpu":
        torch.cuda.synchronize()
    return 2 * n**3 * count / (time.perf_counter() - t0) / 1e9


def interleaved_medians(updates: dict, rounds: int = 5, per_round: int = 3) -> dict[str, float]:
    """Median seconds per call of each `name -> (update, batch)`, timed in alternating rounds so that every
    contender sees the same machine: on this shared VM the speed drifts by tens of percent within minutes,
    so a ratio of two timings taken one after the other is not a measurement."""
    times: dict[str, list[float]] = {name: [] for name in updates}
    for fn, batch in updates.values():
        fn(batch)  # warm-up
    for _ in range(rounds):
        for name, (fn, batch) in updates.items():
            t0 = time.perf_counter()
            for _ in range(per_round):
                fn(batch)
            times[name].append((time.perf_counter() - t0) / per_round)
    return {name: sorted(ts)[len(ts) // 2] for name, ts in times.items()}


def updates_per_second(agent, batch, seconds: float = 2.0) -> float:
    agent.update(batch)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        agent.update(batch)
        n += 1
    if str(agent.device).startswith("cuda"):
        torch.cuda.synchronize()
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--critics", type=int, nargs="+", default=[2, 10, 50])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--bf16", action="store_true")
    p.add_argument("--manual-grad", action="store_true",
                   help="SACConfig(manual_critic_grad=True): hand-derived gradients (agents/common/critic_grads.py)")
    p.add_argument("--corl", metavar="EDAC_PY", help="CORL's algorithms/offline/edac.py: time its EDAC.update "
                   "(eta = 1) beside ours in alternating rounds and print the ratio")
    args = p.parse_args(argv)
    if args.corl:
        return compare_with_corl(args.corl, args.critics, args.threads, args.manual_grad)
    torch.set_num_threads(args.threads)
    peak = matmul_peak_gflops(device=args.device)
    sustained = matmul_sustained_gflops(seconds=args.seconds, device=args.device)
    print(f"fp32 matmul (1024^3, {args.threads} thread(s), {args.device}): peak (best of 5) {peak:.1f} GFLOP/s, "
          f"sustained over {args.seconds:g} s {sustained:.1f} GFLOP/s")
    print("| N | eta | updates/s | GFLOP/update | GFLOP/s | % of peak | % of sustained |\n" + "|---" * 7 + "|")
    for n in args.critics:
        for eta in (0.0, 1.0):
            agent, batch = make_agent_and_batch(n, eta, device=args.device, bf16=args.bf16,
                                                manual_grad=args.manual_grad)
            flops = update_flops(agent, batch)
            ups = updates_per_second(agent, batch, args.seconds)
            print(f"| {n} | {eta:g} | {ups:.1f} | {flops / 1e9:.3f} | {ups * flops / 1e9:.1f} | "
                  f"{100 * ups * flops / 1e9 / peak:.0f} % | {100 * ups * flops / 1e9 / sustained:.0f} % |", flush=True)
    return 0


def compare_with_corl(path: str, critics, threads: int = 1, manual_grad: bool = False) -> int:
    """CORL's EDAC update against ours (autograd) and, with `manual_grad`, ours with the hand-derived gradients
    too, all in the same alternating rounds."""
    torch.set_num_threads(threads)
    corl = load_corl_edac(path)
    names = ["ours"] + (["ours, manual grad"] if manual_grad else [])
    print(f"EDAC update (eta = 1, 3 x 256, batch 256, obs 17, act 6), {threads} thread(s), fp32, median of 5 "
          "alternating rounds of 3 updates\n| N | " + " | ".join(f"{x}: updates/s" for x in names)
          + " | CORL edac.py: updates/s | " + " | ".join(f"{x} / CORL" for x in names) + " |\n"
          + "|---" * (2 + 2 * len(names)) + "|")
    for n in critics:
        contenders = {}
        for name in names:
            agent, batch = make_agent_and_batch(n, 1.0, manual_grad=name != "ours")
            contenders[name] = (agent.update, batch)
        trainer, corl_batch = make_corl_agent_and_batch(corl, n, 1.0)
        med = interleaved_medians({**contenders, "corl": (trainer.update, corl_batch)})
        print(f"| {n} | " + " | ".join(f"{1 / med[x]:.2f}" for x in names) + f" | {1 / med['corl']:.2f} | "
              + " | ".join(f"{med['corl'] / med[x]:.2f}" for x in names) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
