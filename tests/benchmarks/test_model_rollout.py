"""Learned-model throughput: one 50,000-start, k = 5 rollout with the MOPO penalty (fp32, bf16), and
training throughput, each with achieved GFLOP/s against a matmul peak measured in the same run.

The model is the standard ensemble (7 members, 4 x 200 SiLU) at HalfCheetah's sizes (obs 17, act 6),
freshly initialized: compute does not depend on the weights, and HalfCheetah never terminates, so
every one of the 50,000 rows runs all 5 steps (FLOPs = 5 * 50,000 * flops_per_sample exactly).
extra_info holds gflops, matmul_peak_gflops, fraction_of_peak, threads (and samples_per_s for
training). With `--benchmark-disable` each case runs once on a 10x smaller batch (a smoke test).
Issue target: <= 2 s for the fp32 rollout on 2 cores. Threads: `EOR_BENCH_THREADS` (default: torch's
default, the cores); on a machine shared with other jobs use 1, since OpenMP's barriers make
2 threads on 2 busy cores several times slower than 1.
"""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np
import pytest
import torch

from eor_envs.hardware import cpu_has_native_bf16
from eor_envs.learned.dynamics import DTYPES, LearnedModelDynamics
from eor_envs.learned.ensemble import EnsembleConfig, GaussianEnsemble
from eor_envs.learned.training import TrainConfig, train_ensemble
from eor_envs.mujoco.tasks import get_task
from eor_envs.rollout import ArrayStarts, TruncatedRolloutVectorEnv

TASK = get_task("halfcheetah")
K = 5
THREADS = int(os.environ.get("EOR_BENCH_THREADS", torch.get_num_threads()))


@pytest.fixture(autouse=True)
def bench_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    yield
    torch.set_num_threads(before)


def matmul_peak_gflops(dtype: torch.dtype, size: int = 2048, reps: int = 5) -> float:
    """Best-of-`reps` GFLOP/s of one square matmul: the reference peak of this machine and thread count."""
    a, b = torch.randn(size, size).to(dtype), torch.randn(size, size).to(dtype)
    a @ b  # warm-up
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * size ** 3 / best / 1e9


def _model() -> GaussianEnsemble:
    model = GaussianEnsemble(EnsembleConfig(obs_dim=TASK.obs_dim, act_dim=TASK.act_dim), seed=0)
    model.set_standardizer(torch.randn(1000, TASK.obs_dim + TASK.act_dim))
    return model.eval()


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_model_rollout_50k_k5_mopo(benchmark, dtype, expect_bf16_emulation):
    emulated = dtype == "bfloat16" and not cpu_has_native_bf16()
    if emulated and not benchmark.disabled:
        pytest.skip("bf16 is emulated on this CPU (no AVX512-BF16/AMX): timing it would time the emulation")
    n = (500 if emulated else 5_000) if benchmark.disabled else 50_000  # emulated bf16: ~17x slower than fp32
    rng = np.random.default_rng(0)
    with expect_bf16_emulation() if dtype == "bfloat16" else contextlib.nullcontext():
        dyn = LearnedModelDynamics(_model(), TASK.termination_from_obs, penalty="mopo", dtype=dtype)
    env = TruncatedRolloutVectorEnv(dyn, ArrayStarts(rng.normal(size=(1000, TASK.obs_dim))), n, K)
    actions = rng.uniform(-1, 1, size=(K, n, TASK.act_dim))

    def rollout():
        env.reset(seed=0)
        for t in range(K):
            out = env.step(actions[t])
        return out

    benchmark.group = f"model rollout n={n} k={K} mopo"
    peak_before = 0.0 if benchmark.disabled else matmul_peak_gflops(DTYPES[dtype])
    obs, rew, term, trunc, info = benchmark.pedantic(rollout, rounds=1 if benchmark.disabled else 3,
                                                     iterations=1)
    assert trunc.all() and not term.any()  # every row ran all K steps: the FLOP count below is exact
    assert np.isfinite(obs).all() and np.all(info["penalty"] > 0)
    if not benchmark.disabled:
        seconds = benchmark.stats.stats.median
        gflops = dyn.flops_per_step(n) * K / seconds / 1e9
        # the machine may be shared: the peak is the better of just before and just after the rollouts
        peak = max(peak_before, matmul_peak_gflops(DTYPES[dtype]))
        benchmark.extra_info.update(seconds=seconds, gflops=gflops, matmul_peak_gflops=peak,
                                    fraction_of_peak=gflops / peak, threads=torch.get_num_threads(),
                                    target_s_fp32_2_cores=2.0)


def test_training_throughput(benchmark):
    n = 1_200 if benchmark.disabled else 12_000  # 1000 held out when timing; 240 in the smoke run
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, TASK.obs_dim))
    tr = {"observations": obs, "next_observations": obs + 0.1 * rng.normal(size=obs.shape),
          "actions": rng.uniform(-1, 1, size=(n, TASK.act_dim)), "rewards": rng.normal(size=n)}
    cfg = TrainConfig(max_epochs=1)
    peak_before = 0.0 if benchmark.disabled else matmul_peak_gflops(torch.float32)
    result = benchmark.pedantic(lambda: train_ensemble(tr, cfg), rounds=1, iterations=1)
    assert len(result.history) == 1 and result.samples_per_s > 0
    if not benchmark.disabled:
        # forward + backward ~ 3 forwards; samples_per_s counts each transition once (all 7 members)
        gflops = 3 * _model().flops_per_sample() * result.samples_per_s / 1e9
        peak = max(peak_before, matmul_peak_gflops(torch.float32))
        benchmark.extra_info.update(samples_per_s=result.samples_per_s, gflops=gflops, matmul_peak_gflops=peak,
                                    fraction_of_peak=gflops / peak, threads=torch.get_num_threads())
