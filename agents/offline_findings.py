"""The README's MuJoCo findings as checks over the offline archive (results/offline/), as agents.study_findings does
for the grid world: each finding names the archived runs it speaks of, a per-run test, and what the README says
(every such run passes it). `findings_table` prints each with how many archived runs pass and whether the claim
holds; the README's table is a generated block (`<!-- generated: eor train --summarize --findings -->`, refreshed
by `make study-docs`) and a test fails when a newly archived run breaks a claim, so the words change with the data.
A finding over no archived run does not hold: a claim needs a run behind it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .offline import MODEL_BASED
from .offline_archive import ARCHIVE, archived_runs, edge_over_other, k_error, overestimate_ratio


@dataclass(frozen=True)
class OfflineFinding:
    key: str  # the row's name, cited by the README's prose
    runs: str  # which archived runs, in words
    match: Callable[[dict], bool]  # an archived run (agents.offline_archive.archived_runs) -> whether it is one
    test: Callable[[dict, list[dict]], bool]  # the claim for one run (and every archived run, for comparisons)
    says: str  # what the README says of every matching run


# M1's line between an Oracle critic that diverged and one that merely overestimates (its peak mean Q over the
# true value of its final policy at the data); M1a and M1b use the same line the other way round
DIVERGED = 30


def _algo(*algos: str) -> Callable[[dict], bool]:
    return lambda run: run["spec"]["algo"] in algos


def _peak_over_true(run: dict) -> float:
    """The critic's highest mean Q over training over the true value of the final policy at the data."""
    return float(np.nanmax(run["metrics"]["q_mean"])) / run["probe"]["true_value_mean"]


_OF_TRUE = "the true value of its final policy at the data"


def _below_diverged(key: str, runs: str, algo: str) -> OfflineFinding:
    """M1's measure the other way round, for one agent: every run's peak stays below the Oracle's line."""
    return OfflineFinding(key, runs, _algo(algo), lambda r, _: _peak_over_true(r) < DIVERGED,
                          f"its critic's highest mean Q is below {DIVERGED}x {_OF_TRUE}")


def _most(counts: tuple[int, int]) -> bool:
    return counts[0] > 0 and counts[1] > counts[0] / 2


def _all_but_one(counts: tuple[int, int]) -> bool:
    return counts[0] > 0 and counts[1] >= counts[0] - 1


def _bc_score(runs: list[dict]) -> float:
    """BC's mean score over its archived seeds (nan without any: every comparison with it is then False)."""
    scores = [r["score"] for r in runs if r["spec"]["algo"] == "bc"]
    return float(np.mean(scores)) if scores else float("nan")


FINDINGS = (
    OfflineFinding("M1", "Oracle (SAC N = 2 on rollouts in the true simulator)", _algo("oracle"),
                   lambda r, _: _peak_over_true(r) >= DIVERGED,
                   f"its critic's highest mean Q is at least {DIVERGED}x {_OF_TRUE}"),
    # M1's measure and threshold, the other way round: the learned-model agents overestimate, but by less than
    # every Oracle seed. (Until 2026-12-21 M1a read "mean Q stays below 300 at every epoch"; MOPO's seed 2 broke
    # it, 348 at epoch 53, so the claim was replaced by this contrast, which does not pick a threshold of its own.)
    _below_diverged("M1a", "MOPO (lambda = 1, the learned model)", "mopo"),
    _below_diverged("M1b", "MBPO (the learned model, no penalty)", "mbpo"),
    OfflineFinding("M2", "every model-based run (Oracle, MOPO, MBPO, RAVL)", _algo(*MODEL_BASED),
                   lambda r, _: k_error(r["probe"]) > r["probe"]["q_error_mean"],
                   "the error is larger at the states k steps on, where rollouts end, than at the data"),
    OfflineFinding("M3", "every model-based run", _algo(*MODEL_BASED),
                   lambda r, _: r["probe"]["q_err_edge"] > r["probe"]["q_err_other"],
                   "the error is larger at the buffer's edge-of-reach next states than at its other next states"),
    OfflineFinding("M4", "every model-based run", _algo(*MODEL_BASED),
                   lambda r, _: r["probe"]["var_edge"] > r["probe"]["var_other"],
                   "the critics disagree more (ensemble variance) at the buffer's edge-of-reach next states"),
    OfflineFinding("M3t", "every model-based run", _algo(*MODEL_BASED),
                   lambda r, _: _most(edge_over_other(r["metrics"], "q_err")),
                   "over training (the buffer probe every 5 epochs), the error is larger at the buffer's edge-of-reach "
                   "next states at most of its probes"),
    OfflineFinding("M4t", "every model-based run", _algo(*MODEL_BASED),
                   lambda r, _: _all_but_one(edge_over_other(r["metrics"], "var")),
                   "over training, the critics disagree more at those states at all of its probes but at most one"),
    OfflineFinding("M5", "every model-based run", _algo(*MODEL_BASED), lambda r, runs: r["score"] < _bc_score(runs),
                   "its score (100 episodes) is below BC's mean over BC's archived seeds"),
)


def finding_counts(archive: str | Path = ARCHIVE) -> list[dict]:
    """Per finding: `finding`, `n` (archived runs it speaks of), `passed` (of those, the ones its test passes),
    `holds` (n >= 1 and every one passed)."""
    runs = archived_runs(archive)
    out = []
    for f in FINDINGS:
        matched = [r for r in runs if f.match(r)]
        passed = sum(bool(f.test(r, runs)) for r in matched)
        out.append({"finding": f, "n": len(matched), "passed": passed,
                    "holds": bool(matched) and passed == len(matched)})
    return out


def pooled_probes(archive: str | Path = ARCHIVE) -> dict:
    """M3t and M4t's probes pooled over the archived model-based runs: `runs`, `probes`, `error_higher` and
    `variance_higher` (probes where edge-of-reach > other), `median_gap` (edge / other - 1 of the error, over the
    `both_over` probes where both errors are overestimates: a ratio of negatives ranks backwards) and
    `variance_ratio` (min, max of edge / other)."""
    edge, other, var_e, var_o, n_runs = [], [], [], [], 0
    for run in archived_runs(archive):
        m = run["metrics"]
        if run["spec"]["algo"] not in MODEL_BASED or "q_err_edge" not in m:
            continue
        ok = np.isfinite(m["q_err_edge"]) & np.isfinite(m["q_err_other"])
        n_runs += bool(ok.any())
        for dst, col in ((edge, "q_err_edge"), (other, "q_err_other"), (var_e, "var_edge"), (var_o, "var_other")):
            dst.extend(np.asarray(m[col], dtype=float)[ok])
    edge, other, var_e, var_o = map(np.asarray, (edge, other, var_e, var_o))
    gap = overestimate_ratio(edge, other) - 1  # nan where an error is not an overestimate
    over = np.isfinite(gap)
    ratio = var_e / var_o
    return {"runs": n_runs, "probes": len(edge), "error_higher": int((edge > other).sum()),
            "variance_higher": int((var_e > var_o).sum()), "both_over": int(over.sum()),
            "median_gap": float(np.median(gap[over])) if over.any() else float("nan"),
            "variance_ratio": (float(ratio.min()), float(ratio.max())) if len(ratio) else (float("nan"),) * 2}


def findings_table(archive: str | Path = ARCHIVE) -> str:
    """The markdown table of `finding_counts`, then M3t and M4t's probes pooled (`pooled_probes`)."""
    rows = ["| row | runs | archived runs | the README says of each | runs it holds for | holds |", "|" + "---|" * 6]
    for c in finding_counts(archive):
        f = c["finding"]
        rows.append(f"| {f.key} | {f.runs} | {c['n']} | {f.says} | {c['passed']} of {c['n']} | "
                    f"{'yes' if c['holds'] else '**no**'} |")
    pool = pooled_probes(archive)
    if pool["probes"]:
        lo, hi = pool["variance_ratio"]
        whose = "1 run's" if pool["runs"] == 1 else f"{pool['runs']} runs'"
        rows.append(f"\nPooled over the {whose} {pool['probes']} probes over training: the error is "
                    f"larger at the edge-of-reach next states at {pool['error_higher']} (a median gap of "
                    f"{100 * pool['median_gap']:+.0f} % over the {pool['both_over']} probes where both errors are "
                    f"overestimates), the ensemble variance at {pool['variance_higher']} ({lo:.1f}-{hi:.1f}x).")
    return "\n".join(rows) + "\n"
