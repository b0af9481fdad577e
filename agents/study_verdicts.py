"""Which grid-world settings learn, which stay bounded, and which do both: the study's answer counted per
seed from each run's metrics.csv (`eor reproduce gridworld --verdicts --out results/gridworld`).

Per run, at its last logged epoch (a run still short of its planned epochs is judged where it stands, and
its epochs column says so):
- learned: normalized score >= LEARNED_SCORE (50; 100 = optimal, 0 = random), the plain-words summary's test;
- bounded: the mean Q at buffer inputs stayed within [-OVERESTIMATE_BY, 1/(1-gamma)] = [-10, 100] over the
  whole run, and the mean estimate at the buffer's edge-of-reach next states stayed <= 100 (diagnostic epochs;
  the ~1 % of inputs where the paper says the blow-up starts, which the overall mean could hide; not the
  lower end: a critic may err low at edge states it never trains on, 6 archived runs dip below -10 there).
  True values lie in [0, 100] (0 < r <= 1), so leaving that range, above or below, is a critic that no
  policy's values explain; 10 below 0 allows for fitting noise around values of ~0. (On the 305 runs
  archived on 2026-12-19 the edge check changed no verdict: none stayed under 100 overall but not at the edge.)
- overestimating: at the last epoch the estimate exceeds the true value of the current policy by more than
  OVERESTIMATE_BY at the buffer's next states (those that are not edge-of-reach; edge-of-reach ones when
  there are no others): an edge-seeking critic at 70 where every true value is 0 is counted though it
  stayed under the bound. The true value is of rewards alone, while a soft critic also sums the entropy
  bonus (`agents.gridworld_report.overestimates`): that allowance, from the last epoch's alpha and policy entropy,
  is added to the margin, so a fixed-alpha run is not called overestimating for its entropy plateau;
- both: learned, bounded and not overestimating.

`--verdicts --grid` shows the k = 10 sweep as N x eta matrices (`grid_tables`); `--verdicts --compare A B`
sets two settings' counts side by side with Fisher's exact test per verdict (the
seeds of a setting as independent trials): whether a difference in, say, 3 of 6 against 2 of 6 is more than
chance.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from fnmatch import fnmatchcase
from math import comb
from pathlib import Path

import numpy as np

from eor_envs.gridworld.core import GridWorldParams

from .gridworld import GridRunSpec
from .gridworld_report import LEARNED_SCORE, OVERESTIMATE_BY, overestimates, run_label

GAMMA = GridWorldParams().gamma
BOUND = 1.0 / (1.0 - GAMMA)  # 100: rewards lie in (0, 1]
_AGENT_ORDER = {"sac": 0, "oracle": 1, "ravl": 2}
VERDICTS = ("learned", "bounded", "overestimating", "both")


def _last(metrics: dict[str, np.ndarray], key: str) -> float:
    v = metrics.get(key)
    v = v[~np.isnan(v)] if v is not None else np.zeros(0)
    return float(v[-1]) if len(v) else float("nan")


def run_verdict(metrics: dict[str, np.ndarray]) -> dict[str, bool | float]:
    """The four verdicts of one run's metrics (see the module docstring), with the numbers behind them."""
    q = metrics["q_mean"][~np.isnan(metrics["q_mean"])]
    if not len(q):
        raise ValueError("metrics.csv has no q_mean values: the run logged no epoch")
    score = _last(metrics, "score")
    err = _last(metrics, "q_err_other")
    if np.isnan(err):
        err = _last(metrics, "q_err_edge")
    learned = bool(score >= LEARNED_SCORE)
    edge = _edge_estimates(metrics)  # the upper bound only: low estimates there are the unvisited edge's
    bounded = bool(max(q.max(), edge.max(initial=-np.inf)) <= BOUND + 1e-9 and q.min() >= -OVERESTIMATE_BY)
    over = bool(overestimates(err, _last(metrics, "alpha"), _last(metrics, "entropy"), gamma=GAMMA))
    return {"learned": learned, "bounded": bounded, "overestimating": over,
            "both": learned and bounded and not over, "score": score, "q_max": float(q.max()),
            "q_min": float(q.min()), "q_edge_max": float(edge.max()) if len(edge) else float("nan"),
            "q_err": err, "epoch": int(_last(metrics, "epoch"))}


def _edge_estimates(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """The critic's mean estimate at the buffer's edge-of-reach next states, per diagnostic epoch: the true
    value there plus the measured error (NaN where none were in the buffer)."""
    if "q_true_edge" not in metrics or "q_err_edge" not in metrics:
        return np.zeros(0)
    est = metrics["q_true_edge"] + metrics["q_err_edge"]
    return est[np.isfinite(est)]


def verdict_rows(runs: list[dict]) -> list[dict]:
    """One row per setting (run label without the seed), ordered by k, agent, ensemble size, eta, label."""
    by: dict[str, list[dict]] = {}
    for r in runs:
        by.setdefault(run_label(r["spec"]), []).append(r)
    rows = []
    for label, rs in by.items():
        rs = sorted(rs, key=lambda r: r["spec"]["seed"])
        vs = [run_verdict(r["metrics"]) for r in rs]
        spec = rs[0]["spec"]
        counts = {key: sum(v[key] for v in vs) for key in VERDICTS}
        rows.append({
            "n": len(vs), **{f"_{key}": c for key, c in counts.items()},
            **{key: f"{c}/{len(vs)}" for key, c in counts.items()},
            "_runs": [r["dir"].name for r in rs], "_spec": spec,
            "setting": label, "seeds": ",".join(str(r["spec"]["seed"]) for r in rs),
            "epochs": "/".join(str(v["epoch"]) for v in vs),
            "per_seed": "; ".join(f"{v['score']:.0f}, {v['q_min']:.0f}..{v['q_max']:.0f}" for v in vs),
            "_key": (spec["k"], _AGENT_ORDER.get(spec["agent"], 9), spec["num_critics"], spec["eta"], label),
        })
    return sorted(rows, key=lambda r: r["_key"])


def setting_rows(root: Path) -> list[dict]:
    """`verdict_rows` of every run (spec.json + metrics.csv) under `root`; names a missing or empty root."""
    from .gridworld_plots import load_runs

    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"no run directory {root}")
    dirs = sorted(d for d in root.iterdir() if (d / "metrics.csv").is_file() and (d / "spec.json").is_file())
    if not dirs:
        raise FileNotFoundError(f"no runs (spec.json + metrics.csv) under {root}")
    return verdict_rows(load_runs(dirs))


def verdict_table(root: Path) -> str:
    """The markdown verdict table of every run under `root` (finished or not)."""
    rows = setting_rows(root)
    head = ["setting", "seeds", "epochs", "learned", "bounded", "overestimating", "both", "per_seed"]
    names = {"per_seed": "per seed: score, mean Q min..max", "both": "learned, bounded, not overestimating"}
    md = (f"Counts are seeds. learned: score >= {LEARNED_SCORE:.0f}; bounded: mean Q within "
          f"[{-OVERESTIMATE_BY:.0f}, {BOUND:.0f}] throughout, at edge-of-reach next states <= {BOUND:.0f} too; "
          f"overestimating: estimate - true value > "
          f"{OVERESTIMATE_BY:.0f} + the soft critic's entropy bonus at the buffer's next states at the end "
          f"(agents/study_verdicts.py).\n\n")
    md += "| " + " | ".join(names.get(h, h) for h in head) + " |\n|" + "---|" * len(head) + "\n"
    md += "".join("| " + " | ".join(str(r[h]) for h in head) + " |\n" for r in rows)
    return md


def _spec_label(spec: GridRunSpec) -> str:
    """The --verdicts setting label of a spec (as of a run of it)."""
    return run_label({**asdict(spec), "label": spec.label})


def grid_tables(root: Path) -> str:
    """The k = 10 sweep of RAVL's N and eta (issue 3's deliverable 6(c); the setting of
    `agents.gridworld_study.K10`, SAC as N = 2, eta = 0) as one N x eta matrix per verdict, each cell
    "verdict count/seeds" over the runs under `root` ("-": not run). Rows and columns are the sweep's
    (`GRID_N`, `GRID_ETA`) and any other N or eta with a run."""
    from .gridworld_study import GRID_ETA, GRID_N, K10

    def cell_label(n: int, eta: float) -> str:
        spec = replace(K10, agent="sac", num_critics=2, eta=0.0) if n == 2 else replace(K10, num_critics=n, eta=eta)
        return _spec_label(spec)

    cells = {}
    for r in setting_rows(root):
        n, eta = r["_spec"]["num_critics"], r["_spec"]["eta"]
        if (n > 2 or eta == 0.0) and r["setting"] == cell_label(n, eta):
            cells[(n, eta)] = r
    ns = sorted({n for n, _ in cells} | set(GRID_N))
    etas = sorted({eta for _, eta in cells} | set(GRID_ETA))
    setting = _spec_label(K10).split("] ", 1)[1]
    md = (f"Setting: k = {K10.k}, {setting}, auto alpha (the k10-sweep group; N = 2 is SAC). "
          f"Cells: seeds with that verdict / seeds run (- = not run); verdicts as in --verdicts.\n")
    for key in VERDICTS:
        md += (f"\n{key}:\n\n| N \\ eta | " + " | ".join(f"{e:g}" for e in etas) + " |\n|"
               + "---|" * (len(etas) + 1) + "\n")
        for n in ns:
            vals = [cells.get((n, e)) for e in etas]
            md += f"| {n} | " + " | ".join(f"{r[f'_{key}']}/{r['n']}" if r else "-" for r in vals) + " |\n"
    return md


def fisher_greater(a: int, n_a: int, b: int, n_b: int) -> float:
    """One-sided Fisher exact p-value that A's rate (a of n_a) exceeds B's (b of n_b): with the a + b
    successes fixed, the chance that A's n_a trials hold a or more of them (hypergeometric upper tail)."""
    if not (0 <= a <= n_a and 0 <= b <= n_b and n_a > 0 and n_b > 0):
        raise ValueError(f"counts must satisfy 0 <= a <= n_a, 0 <= b <= n_b, n > 0: got {a}/{n_a}, {b}/{n_b}")
    k, n = a + b, n_a + n_b
    return sum(comb(k, x) * comb(n - k, n_a - x) for x in range(a, min(k, n_a) + 1)) / comb(n, n_a)


def _one_setting(rows: list[dict], pattern: str) -> dict:
    """The setting whose label is `pattern`, or whose label or run directory names match it (shell pattern)."""
    exact = [r for r in rows if r["setting"] == pattern]
    hits = exact or [r for r in rows if fnmatchcase(r["setting"], pattern)
                     or any(fnmatchcase(name, pattern) for name in r["_runs"])]
    if len(hits) != 1:
        found = "; ".join(r["setting"] for r in hits[:8]) if hits else "none"
        raise ValueError(f"--compare {pattern!r} must match exactly one setting (a label of --verdicts or a "
                         f"run directory pattern such as 'ravl_k10_N3_eta0.01_*'); it matches {len(hits)}: {found}")
    return hits[0]


def compare_table(root: Path, pattern_a: str, pattern_b: str) -> str:
    """Two settings' verdict counts side by side with one-sided Fisher exact p-values per verdict."""
    rows = setting_rows(root)
    a, b = _one_setting(rows, pattern_a), _one_setting(rows, pattern_b)
    md = (f"A: {a['setting']} (seeds {a['seeds']})\nB: {b['setting']} (seeds {b['seeds']})\n\n"
          "| verdict | A | B | p (A more often) | p (A less often) |\n|---|---|---|---|---|\n")
    for key in VERDICTS:
        ka, kb = a[f"_{key}"], b[f"_{key}"]
        more = fisher_greater(ka, a["n"], kb, b["n"])
        less = fisher_greater(kb, b["n"], ka, a["n"])
        md += f"| {key} | {ka}/{a['n']} | {kb}/{b['n']} | {more:.3f} | {less:.3f} |\n"
    return md + ("\nFisher's exact test, one-sided, seeds as independent trials; the verdicts are those of "
                 "--verdicts (agents/study_verdicts.py).\n")
