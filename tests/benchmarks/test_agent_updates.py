"""pytest-benchmark: one full SAC/EDAC update (critic + actor + alpha), N = 2, 10, 50 critics of
3 x 256, batch 256, with and without the diversity term. The achieved GFLOP/s (matmul FLOPs counted
by torch's profiler), the fp32 matmul peak (burst) and the sustained matmul rate measured right after
the case, in the same process, are stored in extra_info.
Under `--benchmark-disable` each case runs one update, so `make test` stays cheap."""

from __future__ import annotations

import math

import pytest
import torch

from agents.benchmark import make_agent_and_batch, matmul_peak_gflops, matmul_sustained_gflops, update_flops


@pytest.fixture(scope="module")
def peak():
    return matmul_peak_gflops(n=512, repeats=3)


@pytest.mark.parametrize("eta", [0.0, 1.0], ids=["no-div", "div"])
@pytest.mark.parametrize("num_critics", [2, 10, 50])
def test_full_update_speed(benchmark, num_critics, eta, peak):
    torch.set_num_threads(1)
    agent, batch = make_agent_and_batch(num_critics, eta)
    metrics = benchmark.pedantic(agent.update, args=(batch,), rounds=3, iterations=1, warmup_rounds=1)
    assert all(math.isfinite(v) for v in metrics.values())
    stats = getattr(benchmark, "stats", None)
    if stats is not None and getattr(stats, "stats", None) is not None:  # None under --benchmark-disable
        flops = update_flops(agent, batch)
        assert flops > 0 and peak > 0
        gflops = flops / stats.stats.median / 1e9
        sustained = matmul_sustained_gflops(n=512, seconds=1.0)  # right after this case's rounds
        benchmark.extra_info.update({"gflop_per_update": flops / 1e9, "gflops": gflops, "peak_gflops": peak,
                                     "fraction_of_peak": gflops / peak, "sustained_gflops": sustained,
                                     "fraction_of_sustained": gflops / sustained})
