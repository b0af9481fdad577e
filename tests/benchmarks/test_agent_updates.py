"""pytest-benchmark: one full SAC/EDAC update (critic + actor + alpha), N = 2, 10, 50 critics of
3 x 256, batch 256, with and without the diversity term, by autograd and with the hand-derived
gradients (`manual-grad`). The achieved GFLOP/s (matmul FLOPs counted by torch's profiler), the fp32
matmul peak (burst) and the sustained matmul rate measured right after the case, in the same process,
are stored in extra_info.
Under `--benchmark-disable` each case runs one update, so `make test` stays cheap."""

from __future__ import annotations

import math
import os

import pytest
import torch

from agents.benchmark import (
    interleaved_medians,
    load_corl_edac,
    make_agent_and_batch,
    make_corl_agent_and_batch,
    matmul_peak_gflops,
    matmul_sustained_gflops,
    update_flops,
)


@pytest.fixture(scope="module")
def peak():
    """The one-thread peak the one-thread updates are compared with (measured under torch's default thread
    count it was ~1.8x higher: 171.6 vs 92 GFLOP/s on 2 cores)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return matmul_peak_gflops(n=512, repeats=3)
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("manual", [False, True], ids=["autograd", "manual-grad"])
@pytest.mark.parametrize("eta", [0.0, 1.0], ids=["no-div", "div"])
@pytest.mark.parametrize("num_critics", [2, 10, 50])
def test_full_update_speed(benchmark, num_critics, eta, manual, peak):
    """manual-grad: SACConfig(manual_critic_grad=True), the same losses with hand-derived gradients."""
    torch.set_num_threads(1)
    agent, batch = make_agent_and_batch(num_critics, eta, manual_grad=manual)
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


CORL_EDAC = os.environ.get("EOR_CORL_EDAC")


@pytest.mark.skipif(not CORL_EDAC, reason="set EOR_CORL_EDAC to CORL's algorithms/offline/edac.py to time it")
@pytest.mark.parametrize("num_critics", [2, 10, 50])
def test_edac_update_speed_vs_corl(benchmark, num_critics):
    """CORL's EDAC.update (the issue's reference: target >= 2x its updates/s at N = 10) beside ours, eta = 1,
    3 x 256, batch 256, one thread. The benchmark row times CORL's update; extra_info holds both medians from
    alternating rounds in this test and their ratio."""
    torch.set_num_threads(1)
    trainer, corl_batch = make_corl_agent_and_batch(load_corl_edac(CORL_EDAC), num_critics, eta=1.0)
    agent, batch = make_agent_and_batch(num_critics, 1.0)
    manual, _ = make_agent_and_batch(num_critics, 1.0, manual_grad=True)
    metrics = benchmark.pedantic(trainer.update, args=(corl_batch,), rounds=3, iterations=1, warmup_rounds=1)
    assert all(math.isfinite(v) for v in metrics.values())
    stats = getattr(benchmark, "stats", None)
    if stats is not None and getattr(stats, "stats", None) is not None:
        med = interleaved_medians({"ours": (agent.update, batch), "manual": (manual.update, batch),
                                   "corl": (trainer.update, corl_batch)})
        benchmark.extra_info.update({"ours_updates_per_s": 1 / med["ours"], "corl_updates_per_s": 1 / med["corl"],
                                     "ours_over_corl": med["corl"] / med["ours"],
                                     "manual_grad_updates_per_s": 1 / med["manual"],
                                     "manual_grad_over_corl": med["corl"] / med["manual"]})
