"""The grid-world study of issue 3 as data: every setting, in the order it is run (`study_specs`); the
workers that share it live in `agents.study_runner`.

`eor reproduce gridworld --preset study --jobs 2` runs it into `runs/gridworld/`; the demo's runs
(`make demo`) are the study's seed-0 main-k5 rows, so they are shared, not rerun, and only the demo
trains them. `--summarize` prints the grouped table.
Each worker claims the next unclaimed, unfinished run by writing `<run_dir>/claim` under a lock
(`agents.study_claims`: the file names the owner process; a claim whose process is gone is taken
over), so two workers never train the same run, and a stopped study resumes from the runs' checkpoints.

The groups (`study_specs` gives the run order; epochs are stated per group; all use 50,000
rollouts and 1,000 updates per epoch, 5 retained epochs, 3 x 64 networks unless the group varies it):
  main-k5     the demo setting (k = 5 variant, goal outside the reach box): SAC, SAC-OraclePatch,
              RAVL (N=3, eta=1); seeds 1, 2 here (seed 0 is the demo); 40 epochs.
  goal-2,4    the same three agents at k = 5 with the goal (2, 4) well inside the reach box: can the
              bounded agents learn when rollouts see reward? 40 epochs, seed 0; also RAVL (N=10, eta=1)
              and N = 3 without the diversity term (eta = 0, i.e. SAC-N).
  k10         the paper's stated k = 10 (width 64, not the paper's 256): the three agents, 50 epochs;
              then SAC-N (N = 10, eta = 0) and RAVL (N = 5, eta = 1), seeds 1, 2, 0; RAVL (N = 10, eta = 1).
  ravl-sweep  RAVL at k = 5: N = 10 eta = 1 first, then N in {3, 10} x eta in {0, 10}, then N in {5, 7} x
              eta in {0, 1} and eta = 0.1 for N in {3, 10}; at the very end N = 4 x eta in {1, 0}, seeds 0-2,
              and N = 5, eta = 1, seeds 1, 2 (50 epochs); 30 epochs, seed 0 unless said.
  entropy     target entropy 0 (more exploration than -|A| = -2) for SAC-OraclePatch and RAVL (N=3, eta=1);
              at k = 10 for SAC-OraclePatch and SAC-N (N = 10, eta = 0).
  factors     SAC at k = 5 with 5,000 rollouts, with 250 updates per epoch (width 256 at k = 5: the paper
              group), and with bf16 autocast (against the demo's fp32 seed-0 run); at the end SAC at k = 10 with
              width 128, seeds 1, 2, 0 (50 epochs): between width 64 and the paper's 256.
  alpha       alpha fixed at 0.1 instead of auto-tuned (`fixed_alpha_specs`): SAC-OraclePatch (plain and
              soft patch), SAC-N (N = 10) and RAVL (N = 10, eta = 1) at k = 10 (50 epochs) and k = 5
              (30-40 epochs), then SAC; SAC-OraclePatch with the soft patch and auto alpha; seed 0.
              Then (`alpha_followup_specs`, k = 10, alpha 0.1): RAVL N = 10 with eta = 0.01, SAC seeds 1, 2 at
              k = 10 and k = 5, SAC-N seeds 1, 2, RAVL N = 5 and N = 3 (eta = 1), N = 10 with eta = 0.001
              (seeds 0-2), SAC-N and RAVL N = 10 eta = 0.001 at k = 5 (40 epochs), eta = 0.1, RAVL N = 10
              eta = 1 seeds 1, 2, SAC-OraclePatch at k = 5; SAC seeds 1, 2 at k = 10 with alpha 0.01; after the
              paper group's seeds, RAVL N = 10 with eta = 0.01 and 0.1, seeds 1, 2.
  retain      every epoch's rollouts kept (retain 50 = the run length, not 5) at k = 10: SAC-OraclePatch,
              RAVL (N = 10, eta = 1), SAC-N (N = 10), SAC; seeds 1, 2 of OraclePatch, SAC-N and RAVL
              (`retain_specs`); then (`retain_followup_specs`) RAVL (N = 10, eta = 0.1) at k = 10; at k = 5
              with all 40 epochs kept SAC-OraclePatch, SAC-N (N = 10), SAC, RAVL (N = 3, eta = 1);
              SAC seeds 1, 2 at k = 10; RAVL with N = 3 and 5 (eta = 1) at k = 10; SAC-OraclePatch seeds 1, 2
              continued to 100 epochs (last 50 kept); after RAVL (N = 10, eta = 1) seeds 1, 2:
              SAC-OraclePatch with the patch refreshed every 250 updates (100 epochs: it first reached the goal at
              epoch 44), RAVL (N = 10, eta = 1) at k = 5.
  paper       runs of `--preset paper` (k = 10, width 256, 150 epochs): SAC, then SAC-OraclePatch; seed 0;
              at the end SAC seeds 1, 2 (continued to 300 epochs, see below); then the preset's k = 5 half
              (SAC seeds 0-2, SAC-OraclePatch and the preset's RAVL, N = 10, eta = 1; then SAC-OraclePatch
              seeds 1, 2: the first 50 of the preset's 150 epochs each), RAVL at k = 5 seeds 1, 2 (50
              epochs), RAVL at k = 10.
  k10-sweep   RAVL's N and eta at k = 10 (the k10 group's setting: width 64, auto alpha, 50 epochs): N in
              {3, 4, 5, 7} without the term (eta = 0, 3 seeds), N = 4 with eta = 1 (3 seeds), eta = 0.1 at N = 3-5,
              7 and 10, then eta = 0.01 at N = 3-5 and 0.03 at N = 3 (3 seeds), 0.03 at N = 4, 0.3, 3 and 10
              and N = 6, 8, 9 (seed 0); seeds 3-5 of N = 3 (then of N = 4) with eta = 0.01 and with eta = 0;
              then seeds 6-19 of N = 3 with eta = 0.01 and eta = 0, alternating; then (`grid_fill_specs`)
              every cell of N in {3, 4, 5, 7, 10} x eta in {0, 0.01, 0.1, 1, 10} not yet listed, to 3 seeds.
  corl        CORL's EDAC details (update order alpha -> actor -> critic, its initialisation; `--corl`, tagged
              _corl) on RAVL (N = 10, eta = 1) at k = 5 (30 epochs) and k = 10, SAC and the demo's RAVL (N = 3,
              eta = 1) at k = 5, SAC at k = 10; seeds 0-2 (`corl_specs`), claimed before the seeds filled below.
  alpha-eta   (2026-12-20) with alpha fixed at 0.1 at k = 10, SAC-N (N = 10, eta = 0) learned in 3 of 3 seeds
              and RAVL (N = 10, eta = 0.001) in 1 of 3 (one-sided Fisher p = 0.2): does the diversity term
              itself, at 0.1 % of the paper's smallest eta, stop learning? Seeds 3-7 of both, alternating
              (`alpha_eta_specs`), claimed before the seeds filled below.
  (last)      seeds 1, 2 of every goal-2,4, factors and entropy setting run with seed 0 alone (`seed_fill_specs`).
              (eta = 0.01 at N = 3 (3 seeds) and 4 at k = 5 are in ravl-sweep.) Then (`seed_fill_specs`) the
              missing seeds 0-2 of every ravl-sweep, alpha, retain and k10-sweep setting, seed 1 of each first.
              Last, the paper group's RAVL at k = 10, seeds 1, 2 (~2.5 h each): every setting has 3 seeds.
"""

from __future__ import annotations

import functools
from dataclasses import replace

from .gridworld import GridRunSpec
from .reproduce import preset_spec

_SAC = GridRunSpec(agent="sac", k=5, epochs=40)
_ORACLE = replace(_SAC, agent="oracle")
_RAVL = replace(_SAC, agent="ravl", num_critics=3, eta=1.0)
MAIN = (_SAC, _ORACLE, _RAVL)
K10 = replace(_RAVL, k=10, epochs=50)  # the k10 and k10-sweep groups' RAVL: the paper's k, width 64, auto alpha


def _paper(agent: str, seed: int = 0, k: int = 10) -> GridRunSpec:
    """A run of `eor reproduce gridworld --preset paper` (its k = 10 half unless `k` says otherwise)."""
    return preset_spec("paper", agent, k=k, seed=seed)


def fixed_alpha_specs(alpha: float = 0.1) -> list[tuple[str, GridRunSpec]]:
    """Every bounded agent stopped exploring as auto-tuned alpha fell to 1e-4 (target entropy 0 did not stop
    the fall): with alpha held at 0.1 the entropy bonus (<= 0.1 log 4 per step) keeps rollouts spreading
    while a reward of up to 1 at the goal still dominates it. Soft values are then bounded by
    100 (1 + 0.1 log 4) = 113.9, not 100. First the bounded agents (can they learn now?), then SAC."""
    k10 = replace(_RAVL, k=10, epochs=50, alpha=alpha)
    oracle10 = replace(_ORACLE, k=10, epochs=50)
    return [("alpha", s) for s in (
        replace(oracle10, alpha=alpha),
        # The plain patch (~0 at the overshooting policy's edge states) sat ~13 below the soft values
        # (~13 = 0.1 x entropy 1.3 / (1 - gamma)) around it: patch the soft value; and with auto alpha too.
        replace(oracle10, alpha=alpha, soft_patch=True),
        replace(oracle10, soft_patch=True),
        replace(_RAVL, num_critics=10, epochs=30, alpha=alpha),
        replace(k10, num_critics=10, eta=0.0),
        replace(_ORACLE, alpha=alpha, soft_patch=True),
        replace(_SAC, alpha=alpha),
        replace(k10, num_critics=10),
        replace(_SAC, k=10, epochs=50, alpha=alpha),
    )]


def retain_specs(epochs: int = 50) -> list[tuple[str, GridRunSpec]]:
    """`--probe` showed every bounded agent at k = 10 valuing the goal at or below the start: the goal's
    transitions (seen in epochs ~5-10) leave the 5-epoch buffer once the policy stops going there, and
    the ensemble min or the patched values then extrapolate low. Keep every epoch's rollouts (retain =
    the run length; ~25M transitions, ~1 GB in memory and per checkpoint at k = 10)."""
    oracle = replace(_ORACLE, k=10, epochs=epochs, buffer_retain_epochs=epochs)
    ravl = replace(_RAVL, k=10, epochs=epochs, buffer_retain_epochs=epochs, num_critics=10)
    sac_n = replace(ravl, eta=0.0)
    # SAC-OraclePatch learned here (seed 0, from epoch 21), then SAC-N (seed 0, epoch 38): their seeds first.
    return [("retain", s) for s in (oracle, ravl, replace(oracle, seed=1), replace(oracle, seed=2), sac_n,
                                     replace(sac_n, seed=1), replace(sac_n, seed=2),
                                     replace(_SAC, k=10, epochs=epochs, buffer_retain_epochs=epochs),
                                     replace(ravl, seed=1), replace(ravl, seed=2))]


def retain_followup_specs() -> list[tuple[str, GridRunSpec]]:
    """After the retain runs at k = 10 (SAC-N with N = 10 learned in seed 0, RAVL with eta = 1 did not):
    does a small diversity weight keep SAC-N's learning; does keeping every epoch change the demo's k = 5
    (goal outside the reach box; all 40 epochs kept, ~10M transitions), where no retain-5 bounded agent
    learned; does it stop SAC's collapse (k = 10 seeds 1, 2 collapsed with 5 epochs kept)? Then RAVL's
    smaller ensembles, and SAC-OraclePatch seeds 1, 2 continued. Seed 0 unless stated."""
    ravl10 = replace(_RAVL, k=10, epochs=50, buffer_retain_epochs=50, num_critics=10, eta=0.1)
    k5 = [replace(s, buffer_retain_epochs=s.epochs) for s in MAIN]
    sac10 = replace(_SAC, k=10, epochs=50, buffer_retain_epochs=50)
    oracle10 = replace(sac10, agent="oracle", epochs=100)  # seeds 1, 2 had just found the goal at epoch 50
    # SAC learned in 2 of 3 seeds at k = 10 with every epoch kept: RAVL with the smaller ensembles there.
    small = [replace(ravl10, num_critics=n, eta=1.0) for n in (3, 5)]
    return [("retain", s) for s in (ravl10, k5[1], replace(k5[2], num_critics=10, eta=0.0),
                                     replace(sac10, seed=1), replace(sac10, seed=2), k5[0], k5[2], *small,
                                     replace(oracle10, seed=1), replace(oracle10, seed=2),
                                     # SAC-OraclePatch alternated goal / overshoot every other epoch (3 seeds,
                                     # to epoch 100): is it the patch's once-per-epoch staleness?
                                     replace(oracle10, patch_every=250),
                                     replace(k5[2], num_critics=10))]


def alpha_followup_specs(alpha: float = 0.1) -> list[tuple[str, GridRunSpec]]:
    """With alpha fixed at 0.1 at k = 10, SAC-N (N = 10, eta = 0) learned (score ~97 from epoch ~13, bounded)
    while RAVL (N = 10, eta = 1) stayed at mu0 with a critic flat in states and actions (min-Q 9.4 everywhere
    on the probe, true 0-54): exploration is not what the diversity term lacks. Rewards here are <= 1 per step
    and TD errors near mu0 ~0, so eta = 1 outweighs the TD loss far more than on MuJoCo's rewards: is a
    smaller eta RAVL that learns? Does fixed alpha stop the small ensembles' collapse? SAC-N's other seeds."""
    k10 = replace(_RAVL, k=10, epochs=50, alpha=alpha, num_critics=10)
    # eta = 0.01 sat near the diversity floor from epoch 1 too (cosines are scale-free: where Q barely depends
    # on the action, cancelling the critics' action-gradients costs no TD error): then eta = 0.001.
    # Plain SAC with alpha 0.1 learned at k = 10 and did not collapse at k = 5 (seed 0 each; with auto alpha seed 0
    # learned at k = 10 and collapsed at k = 5): is the collapse tied to alpha falling to ~0? Their seeds 1, 2.
    sac = [replace(_SAC, k=k, epochs=e, alpha=alpha, seed=seed) for k, e in ((10, 50), (5, 40)) for seed in (1, 2)]
    # RAVL with eta = 0.001 learned (seed 0): its seeds 1, 2; and at k = 5, where SAC seed 1 collapsed with alpha 0.1.
    small_eta = replace(k10, eta=0.001)
    k5 = replace(_RAVL, num_critics=10, alpha=alpha)
    return [("alpha", s) for s in (replace(k10, eta=0.01), *sac, replace(k10, eta=0.0, seed=1),
                                    replace(k10, eta=0.0, seed=2), replace(k10, num_critics=5),
                                    replace(k10, num_critics=3), small_eta, replace(small_eta, seed=1),
                                    replace(small_eta, seed=2), replace(k5, eta=0.0), replace(k5, eta=0.001),
                                    replace(k10, eta=0.1), replace(k10, seed=1), replace(k10, seed=2),
                                    replace(_ORACLE, alpha=alpha),  # the patch where SAC seed 1 collapsed
                                    # SAC seeds 1, 2 at k = 10 collapsed with auto alpha, learned with 0.1: and 0.01?
                                    *(replace(_SAC, k=10, epochs=50, alpha=alpha / 10, seed=sd) for sd in (1, 2)))]


def corl_specs() -> list[tuple[str, GridRunSpec]]:
    """(2026-12-20) A paper-fidelity review found two departures from CORL's EDAC, the paper's base (appendix D):
    SAC's update order (critic -> actor -> alpha; CORL runs alpha -> actor -> critic, "which gives better
    results") and the initialisation (CORL: hidden biases 0.1, near-zero actor heads, so the first policy is
    tanh(N(0, 1)) everywhere). Every archived run used ours. Do CORL's details change the open findings: RAVL
    (N = 10, eta = 1) never leaving mu0 at k = 5 and k = 10, the demo's RAVL (N = 3) and SAC collapsing at k = 5,
    SAC learning at k = 10 in 1 of 3 seeds at width 64? Seed 0 of each, then seeds 1, 2 (~40 min per seed on a
    free core)."""
    settings = [replace(_RAVL, num_critics=10, epochs=30), replace(K10, num_critics=10), _SAC, _RAVL,
                replace(_SAC, k=10, epochs=50)]
    return [("corl", replace(s, corl=True, seed=seed)) for seed in (0, 1, 2) for s in settings]


def alpha_eta_specs(seeds: range = range(3, 8)) -> list[tuple[str, GridRunSpec]]:
    """SAC-N and RAVL with eta = 0.001 (N = 10, k = 10, alpha 0.1, 50 epochs) for more seeds, one pair per seed:
    a partial pass leaves both settings with as many seeds (~12 min per run on a free core)."""
    k10 = replace(_RAVL, k=10, epochs=50, alpha=0.1, num_critics=10)
    return [("alpha-eta", replace(k10, eta=eta, seed=seed)) for seed in seeds for eta in (0.0, 0.001)]


def study_specs() -> list[tuple[str, GridRunSpec]]:
    """(group, spec) in run order: the settings as they were planned, then the seeds that give each 3."""
    out = planned_specs()
    out += seed_fill_specs(out, MORE_SEEDS, seed_major=False)
    # A new question before more seeds of answered ones (the runs below were still pending when it was added).
    out += corl_specs()
    out += alpha_eta_specs()
    out += seed_fill_specs(out, THREE_SEEDS)
    # `--preset paper`'s RAVL at k = 10 stayed at mu0 for 150 epochs in seed 0 (2026-12-18): its seeds 1, 2, last
    # (~2.5 h each alone on 2 cores: `--jobs 1 --threads 2 --only 'ravl_k10_N10_eta1_w256_*'`).
    return out + [("paper", _paper("ravl", seed)) for seed in (1, 2)]


def planned_specs() -> list[tuple[str, GridRunSpec]]:
    """(group, spec) of the settings in the order they were added, each with the seeds it was planned with."""
    out: list[tuple[str, GridRunSpec]] = []
    sweep = [("ravl-sweep", replace(_RAVL, num_critics=n, eta=eta, epochs=30))
             for n, eta in ((10, 1.0), (3, 0.0), (10, 0.0), (3, 10.0), (10, 10.0))]
    out += [("main-k5", replace(s, seed=1)) for s in MAIN]
    out += sweep[:1]  # N = 10, eta = 1: the paper's RAVL ensemble size, after N = 3 collapsed in the demo
    out += [("goal-2,4", replace(s, goal=(2.0, 4.0))) for s in MAIN]
    out += [("goal-2,4", replace(sweep[0][1], goal=(2.0, 4.0), epochs=40))]  # RAVL N = 10 when reward is seen
    # RAVL N = 3 collapsed at goal (2, 4) where SAC learned: is it the diversity term or the 3-critic min?
    out += [("goal-2,4", replace(_RAVL, goal=(2.0, 4.0), eta=0.0))]
    out += [("k10", replace(s, k=10, epochs=50)) for s in MAIN]
    out += sweep[1:]
    out += [("factors", replace(_SAC, bf16=True))]
    out += [("main-k5", replace(s, seed=2)) for s in MAIN]
    out += [("entropy", replace(s, target_entropy=0.0)) for s in (_ORACLE, _RAVL)]
    out += [("factors", replace(_SAC, num_rollouts=5000)), ("factors", replace(_SAC, updates_per_epoch=250))]
    out += [("k10", replace(s, k=10, epochs=50, seed=seed)) for seed in (1, 2) for s in MAIN]
    # The paper's own setting (`--preset paper`'s first run): ~30 CPU-s per epoch, ~75 CPU-min.
    out += [("paper", _paper("sac"))]
    # Between N = 3 (collapses) and N = 10 (never learns): is there a RAVL that does both?
    mid = [("ravl-sweep", replace(_RAVL, num_critics=n, eta=eta, epochs=30))
           for n, eta in ((5, 1.0), (5, 0.0), (7, 1.0), (7, 0.0), (3, 0.1), (10, 0.1))]
    out += mid[:2]
    # At k = 10 the goal is inside the reach and SAC collapsed in 2 of 3 seeds: the one setting here
    # where a fix has something to fix and something to learn. A 10-critic ensemble without (SAC-N)
    # and a 5-critic one with the diversity term.
    k10 = K10
    out += [("k10", replace(k10, num_critics=10, eta=0.0, seed=seed)) for seed in (1, 2, 0)]
    # Every bounded agent at k = 10 stopped exploring (alpha -> 1e-4..1e-5, policy parked at mu0) before it
    # found the goal: with target entropy 0, do the oracle fix and the 10-critic min learn?
    out += [("entropy", replace(_ORACLE, k=10, epochs=50, target_entropy=0.0))]
    out += [("k10", replace(k10, num_critics=5, seed=1))]
    out += [("entropy", replace(k10, num_critics=10, eta=0.0, target_entropy=0.0))]
    alpha = fixed_alpha_specs()
    out += alpha[:3]  # SAC-OraclePatch with alpha 0.1 (plain and soft patch), and the soft patch alone
    # The paper preset's RAVL ensemble (N = 10, eta = 1) at k = 10, width 64: never run at auto alpha.
    out += [("k10", replace(k10, num_critics=10))]
    follow = retain_followup_specs()
    continued = {s.run_name for _, s in follow}  # OraclePatch seeds 1, 2: the same runs, to 100 epochs
    retain = [r for r in retain_specs() if r[1].run_name not in continued]
    out += retain[:-2] + follow[:-2] + retain[-2:] + follow[-2:]  # RAVL eta = 1 seeds 1, 2 near the end
    # SAC learned at the paper's width 256 where it mostly failed at width 64: the paper's fix there.
    # ~60 s wall per epoch on a shared core; parked near mu0 in epochs 10-25, moving again from 26.
    out += [("paper", _paper("oracle"))]
    # --probe: the parked OraclePatch critics hold a flat overestimate at the start (26 vs true 0, left from
    # the early soft values of alpha ~1) while the edge is patched ~0: a small fixed alpha keeps that
    # entropy plateau small (<= 0.01 log 4 / (1 - gamma) = 1.4) from the first epoch.
    out += [("alpha", replace(_ORACLE, k=10, epochs=50, alpha=0.01))]
    out += alpha[3:]
    out += [("k10", replace(k10, num_critics=5, seed=seed)) for seed in (2, 0)]
    out += mid[2:]
    # (SAC at k = 5, width 256, 20 epochs was queued here, never run: `--preset paper`'s k = 5 runs below.)
    out += alpha_followup_specs()
    # `--preset paper`'s SAC learned in seed 0 (width 256) where width 64 collapsed in seeds 1, 2: its seeds 1, 2.
    # The paper (section 5.2) puts SAC's decline at epochs 25-160 and its edge-of-reach collapse *after* epoch
    # 160, past the preset's 150: these two runs (150 epochs learned, bounded) continue to 300 from their
    # checkpoints to test that timeline.
    out += [("paper", replace(_paper("sac", seed), epochs=300)) for seed in (1, 2)]
    # RAVL (N = 10) with alpha 0.1: eta = 0.001 learned in 1 of 3 seeds, eta = 0.01 and 0.1 (seed 0) did not.
    ravl = replace(_RAVL, k=10, epochs=50, alpha=0.1, num_critics=10)
    out += [("alpha", replace(ravl, eta=eta, seed=seed)) for eta in (0.01, 0.1) for seed in (1, 2)]
    # Those SAC seeds learned by epoch 14 at width 256 and were edge-seeking by epoch 50 at width 64: width 128?
    out += [("factors", replace(_SAC, k=10, epochs=50, hidden=128, seed=seed)) for seed in (1, 2, 0)]
    # SAC does not collapse at k = 10 at the paper's width 256 (3 of 3 seeds): the preset's k = 5 half, where
    # width 64 collapsed in 3 of 3. The first 50 of its 150 epochs for each agent (SAC's seeds 0, 1 were
    # edge-seeking with mean Q 250-360 by epoch 27), the preset's RAVL (N = 10, eta = 1; ~2 min per epoch on one
    # core) early since it is the slowest. `--preset paper` continues these run directories to 150 epochs.
    k5 = [_paper("sac", 0, k=5), _paper("sac", 1, k=5), _paper("ravl", k=5), _paper("sac", 2, k=5),
          _paper("oracle", k=5)]
    # SAC collapsed there in 3 of 3 seeds (mean Q 1,676-2,635 at epoch 50): SAC-OraclePatch's seeds 1, 2 next.
    k5 += [_paper("oracle", seed, k=5) for seed in (1, 2)]
    out += [("paper", replace(s, epochs=50)) for s in k5]
    # k = 5 is where SAC collapses (3 of 3 seeds): the preset's RAVL there needs its seeds 1, 2 as well, before
    # the long k = 10 run (queued 2026-12-16, not yet run; ~2 min per epoch on one core).
    out += [("paper", replace(_paper("ravl", seed, k=5), epochs=50)) for seed in (1, 2)]
    # The paper's fix in the paper's setting had 1 seed (parked near mu0 for 110 epochs, alpha rising from
    # epoch 80): its seeds 1, 2 (~35 s per epoch on one core, ~1.5 h each).
    out += [("paper", _paper("oracle", seed)) for seed in (1, 2)]
    # ~5.8 h on one core beside another worker, ~2.5 h alone with --threads 2: spans sessions through its
    # checkpoints where runs/ survives.
    out += [("paper", _paper("ravl"))]
    # The k = 5 sweep's boundary (2026-12-17): with eta = 1, N = 3 collapses and N = 5 stays at mu0; without
    # the diversity term N = 5 heads to a corner (mean Q 34) and N = 10 stays: N = 4 (and N = 7, above) locate
    # it. Seed 0 of each eta first, then seeds 1, 2 of each; first run to epoch 30 like the rest of the sweep
    # (eta = 1 was then bounded in seed 0, at 363 in seed 1, heading out in seed 2), then continued to 50.
    out += [("ravl-sweep", replace(_RAVL, num_critics=4, eta=eta, epochs=50, seed=seed))
            for eta, seed in ((1.0, 0), (0.0, 0), (1.0, 1), (1.0, 2), (0.0, 1), (0.0, 2))]
    # N = 4 with eta = 1 collapsed in 2 of 3 seeds by epoch 50: is N = 5 (bounded in seed 0 at 30) bounded at 50?
    out += [("ravl-sweep", replace(_RAVL, num_critics=5, eta=1.0, epochs=50, seed=seed)) for seed in (1, 2)]
    # k = 5 has nothing to learn; k = 10 (goal inside the reach) is where a fix must both learn and stay
    # bounded. There SAC (N = 2) learned in 1 of 3 seeds, N = 3 with eta = 1 collapsed in 3 of 3, and N = 5
    # (eta = 1) and N = 10 (eta = 0 or 1) parked at mu0 (2026-12-17): the ensembles between, at auto alpha.
    # Seed 0 of each first; 8-15 min per run on one core (measured 2026-12-17; eta > 0 and larger N slower).
    sweep10 = [(3, 0.0), (4, 0.0), (4, 1.0), (5, 0.0)]
    out += [("k10-sweep", replace(k10, num_critics=n, eta=eta, seed=seed))
            for seed in (0, 1, 2) for n, eta in sweep10]
    # A small diversity weight on the small ensembles (2026-12-17): does eta = 0.1 keep N = 3-5 learning
    # (as eta = 0 lets N = 3 and 5 learn) while damping the collapse eta = 1 does not prevent at N = 4?
    small_eta = [("k10-sweep", replace(k10, num_critics=n, eta=0.1, seed=seed))
                 for seed in (0, 1, 2) for n in (3, 4, 5)]
    out += small_eta[:3]
    out += [("k10-sweep", replace(k10, num_critics=n, eta=eta)) for n, eta in ((7, 0.0), (7, 1.0), (10, 0.1))]
    # N = 7 without the term learned in seed 0: its other seeds before the remaining eta = 0.1 seeds.
    out += [("k10-sweep", replace(k10, num_critics=7, eta=0.0, seed=seed)) for seed in (1, 2)]
    # The rest of the grid (2026-12-17, third session), seed 0 each, before more seeds of the eta = 0.1
    # settings that failed in seed 0: eta = 0.01 (a trace of the term on N = 3, which learned in 2 of 3 seeds
    # without it, and on N = 4, 5); eta = 0.3 (between 0.1 and 1); eta = 10 (the top) at N = 3, 5, 10;
    # the sizes not yet tried (N = 6, 8, 9, eta = 0); eta = 3 at N = 3, 4.
    grid = [(3, 0.01), (4, 0.01), (5, 0.01), (3, 0.3), (4, 0.3), (5, 0.3), (3, 10.0), (5, 10.0), (10, 10.0),
            (6, 0.0), (8, 0.0), (9, 0.0), (3, 3.0), (4, 3.0)]
    out += [("k10-sweep", replace(k10, num_critics=n, eta=eta)) for n, eta in grid[:3]]
    # N = 3 and 4 with eta = 0.01 learned in seed 0 (score ~99, mean Q ~72 at epoch 40): the first runs with the
    # diversity term to learn at k = 10 with auto alpha. Their seeds 1, 2 first, then eta = 0.03 (between the
    # 0.01 that learned and the 0.1 that did not), then the rest of the grid.
    out += [("k10-sweep", replace(k10, num_critics=n, eta=0.01, seed=seed)) for seed in (1, 2) for n in (3, 4, 5)]
    # The same small weight at k = 5 (the demo's setting, 40 epochs), where SAC collapses in 3 of 3 seeds and the
    # demo's RAVL (N = 3, eta = 1) too: does eta = 0.01 stay bounded there?
    out += [("ravl-sweep", replace(_RAVL, num_critics=n, eta=0.01)) for n in (3, 4)]
    out += [("k10-sweep", replace(k10, num_critics=n, eta=0.03)) for n in (3, 4)]
    # N = 3 with eta = 0.03 learned in seed 0 as well (score 96, mean Q 71): its seeds 1, 2 before the wider grid.
    out += [("k10-sweep", replace(k10, num_critics=3, eta=0.03, seed=seed)) for seed in (1, 2)]
    # (2026-12-17, fourth session) eta = 0.01 is the sweep's tuned 2-D weight and becomes the demo's RAVL: its
    # k = 5 seeds 1, 2 (is it bounded in 3 of 3 where eta = 1 collapsed in 3 of 3?), then seeds 3-5 of N = 3 at
    # k = 10 with and without the term (2 of 3 learned either way: more seeds to separate them), before the
    # rest of the grid (whose first two runs were partly done).
    out += [("ravl-sweep", replace(_RAVL, eta=0.01, seed=seed)) for seed in (1, 2)]
    out += [("k10-sweep", replace(k10, num_critics=3, eta=eta, seed=seed)) for seed in (3, 4, 5) for eta in (0.01, 0.0)]
    out += [("k10-sweep", replace(k10, num_critics=n, eta=eta)) for n, eta in grid[3:]]
    # Over 6 seeds N = 3 learned in 3 with eta = 0.01 and 2 without, overestimating in 0 and 2: seeds 3-5 of N = 4
    # (2 of 3 learned with the term, 1 of 3 without) ask whether that holds at the next size.
    out += [("k10-sweep", replace(k10, num_critics=4, eta=eta, seed=seed)) for seed in (3, 4, 5) for eta in (0.01, 0.0)]
    out += small_eta[3:]
    # (2026-12-17, fifth session) 6 seeds of N = 3 did not separate eta = 0.01 from eta = 0 (learned 3 vs 2,
    # overestimated 0 vs 2; Fisher p = 0.5, 0.23): seeds 6-19 of both, alternating, so a partial set stays paired.
    # (Over the 20: learned 10 vs 8, overestimated 3 vs 4, p = 0.38, 0.50: no difference.)
    out += [("k10-sweep", replace(k10, num_critics=3, eta=eta, seed=seed))
            for seed in range(6, 20) for eta in (0.01, 0.0)]
    out += grid_fill_specs({s.run_name for _, s in out})
    return out


# Groups whose settings get the seeds of 0-2 they lack, cheapest first. MORE_SEEDS (2026-12-17, sixth session): the
# question-(b) settings run with seed 0 alone (goal position, rollouts and updates per epoch, bf16, target entropy),
# group by group. THREE_SEEDS (2026-12-18, tenth session): 41 settings of these groups had one or two seeds.
MORE_SEEDS = ("factors", "goal-2,4", "entropy")
THREE_SEEDS = ("ravl-sweep", "alpha", "retain", "k10-sweep")  # k = 5 and 30-50 epochs first


def seed_fill_specs(listed: list[tuple[str, GridRunSpec]], groups: tuple[str, ...],
                    seed_major: bool = True) -> list[tuple[str, GridRunSpec]]:
    """The issue asks for 3 seeds of every setting tried: the runs of seeds 0-2 that the settings of `groups` in
    `listed` lack, seed 1 before seed 2. seed_major: seed 1 of every setting before any seed 2 (a partial pass
    leaves 2 seeds everywhere), groups in `groups` order within a seed; otherwise group by group. A setting is a
    spec with its seed set to 0; a run whose name is already listed (e.g. a seed continued to more epochs in
    another setting) is not added again."""
    settings: dict[GridRunSpec, str] = {}
    for group, spec in listed:
        if group in groups:
            settings.setdefault(replace(spec, seed=0), group)
    names = {s.run_name for _, s in listed}
    order = [(seed, group) for seed in (1, 2, 0) for group in groups]
    if not seed_major:
        order = [(seed, group) for group in groups for seed in (1, 2, 0)]
    out = []
    for seed, group in order:
        for spec in (spec for spec, g in settings.items() if g == group):
            run = replace(spec, seed=seed)
            if run.run_name not in names:
                names.add(run.run_name)
                out.append((group, run))
    return out


GRID_N = (3, 4, 5, 7, 10)
GRID_ETA = (0.0, 0.01, 0.1, 1.0, 10.0)


def grid_fill_specs(listed: set[str]) -> list[tuple[str, GridRunSpec]]:
    """(2026-12-17, sixth session) The issue's sweep, N from 3 to 10 by eta from 0 to 10 at k = 10 (`K10`), filled
    to 3 seeds per cell: the runs of that grid not listed before (`listed`: run names), seed 0 of every cell
    first, then seeds 1, 2, the smaller ensembles first within each (faster, and the closer to learning)."""
    cells = [(n, eta) for n in GRID_N for eta in GRID_ETA]
    specs = [replace(K10, num_critics=n, eta=eta, seed=seed) for seed in (0, 1, 2) for n, eta in cells]
    return [("k10-sweep", s) for s in specs if s.run_name not in listed]


def group_of(run_name: str) -> str:
    """The study group of a run directory's name ('other' for runs outside the study)."""
    return _groups().get(run_name, "other")


@functools.cache
def _groups() -> dict[str, str]:  # built once: the run list is fixed in code (~8 ms a build)
    groups = {s.run_name: g for g, s in study_specs()}
    groups.update({replace(s, seed=0).run_name: "main-k5" for s in MAIN})  # the demo's runs
    return groups
