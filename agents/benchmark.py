"""Speed of the full SAC/EDAC update (critic + actor + alpha + target), in updates/s and achieved
GFLOP/s against the fp32 matmul peak measured in the same process.

FLOPs are counted, not estimated: torch's profiler (`with_flops=True`) records the FLOPs of the
matmul-type ops of one real update (forward, backward and, with eta > 0, the double backward of the
diversity term; FlopCounterMode cannot follow `autograd.grad(create_graph=True)`, the profiler can;
both agree, 1.259 GFLOP, on the update without the diversity term).
`python -m agents.benchmark` prints the table for N = 2, 10, 50 with and without the diversity term
(3 x 256, batch 256, as CORL's EDAC); tests/benchmarks/test_agent_updates.py times
the same updates with pytest-benchmark. The target is stated against the burst peak; the sustained
matmul rate over the same seconds is printed beside it, since a shared VM rarely keeps its burst up.
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.profiler import ProfilerActivity, profile

from .sac import SAC, SACConfig


def make_agent_and_batch(num_critics: int, eta: float, obs_dim: int = 17, act_dim: int = 6, hidden: int = 256,
                         layers: int = 3, batch_size: int = 256, device: str = "cpu", bf16: bool = False):
    cfg = SACConfig(obs_dim=obs_dim, act_dim=act_dim, num_critics=num_critics, eta=eta, hidden=hidden,
                    layers=layers, batch_size=batch_size, device=device, autocast_bf16=bf16)
    agent = SAC(cfg, seed=0)
    g = torch.Generator().manual_seed(0)
    batch = {"obs": torch.randn(batch_size, obs_dim, generator=g), "act": torch.rand(batch_size, act_dim, generator=g),
             "rew": torch.rand(batch_size, generator=g), "next_obs": torch.randn(batch_size, obs_dim, generator=g),
             "done": torch.zeros(batch_size)}
    return agent, {k: v.to(device) for k, v in batch.items()}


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


def updates_per_second(agent: SAC, batch, seconds: float = 2.0) -> float:
    agent.update(batch)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        agent.update(batch)
        n += 1
    if agent.device.type == "cuda":
        torch.cuda.synchronize()
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--critics", type=int, nargs="+", default=[2, 10, 50])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--bf16", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    peak = matmul_peak_gflops(device=args.device)
    sustained = matmul_sustained_gflops(seconds=args.seconds, device=args.device)
    print(f"fp32 matmul (1024^3, {args.threads} thread(s), {args.device}): peak (best of 5) {peak:.1f} GFLOP/s, "
          f"sustained over {args.seconds:g} s {sustained:.1f} GFLOP/s")
    print("| N | eta | updates/s | GFLOP/update | GFLOP/s | % of peak | % of sustained |\n" + "|---" * 7 + "|")
    for n in args.critics:
        for eta in (0.0, 1.0):
            agent, batch = make_agent_and_batch(n, eta, device=args.device, bf16=args.bf16)
            flops = update_flops(agent, batch)
            ups = updates_per_second(agent, batch, args.seconds)
            print(f"| {n} | {eta:g} | {ups:.1f} | {flops / 1e9:.3f} | {ups * flops / 1e9:.1f} | "
                  f"{100 * ups * flops / 1e9 / peak:.0f} % | {100 * ups * flops / 1e9 / sustained:.0f} % |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
