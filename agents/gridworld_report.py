"""The grid world's report: the results table per setting (seeds pooled), the thresholds behind its verdicts
(`overestimates`, `LEARNED_SCORE`), the plain-words summary, `--summarize`'s tables and `write_report`'s figures
2-4 and results.md (what `eor reproduce gridworld` writes into runs/gridworld/)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eor_envs.atomic import atomic_write_bytes

from .gridworld import GridRunSpec


def setting_names(runs: list[dict]) -> list[str]:
    """Each run's name for pooling its seeds: the agent's label ("SAC [k=5]"), or the full setting
    (`run_label`) where runs of different settings (width, alpha, a variant) share that label."""
    settings: dict[str, set[str]] = {}
    for r in runs:
        settings.setdefault(r["label"], set()).add(run_label(r["spec"]))
    return [r["label"] if len(settings[r["label"]]) == 1 else run_label(r["spec"]) for r in runs]


def results_table(runs: list[dict]) -> tuple[list[dict], str]:
    """Per agent (over seeds): normalized score, final mean Q, max mean Q, Q error at edge-of-reach
    and other states (last diagnostic), edge share of the buffer, share patched over training."""
    by: dict[str, list[dict]] = {}
    for r, name in zip(runs, setting_names(runs), strict=True):
        by.setdefault(name, []).append(r)
    rows = []
    for label, rs in by.items():
        def last(key, rs=rs):
            vals = []
            for r in rs:
                v = r["metrics"].get(key)
                v = v[~np.isnan(v)] if v is not None else np.zeros(0)
                if len(v):
                    vals.append(v[-1])
            return np.array(vals)
        def fmt(vals, d=1):
            if len(vals) == 0:
                return "n/a"
            return f"{vals.mean():.{d}f}" + (f" ± {vals.std():.{d}f}" if len(vals) > 1 else "")
        patched = np.array([np.nanmean(r["metrics"]["patched_share"]) for r in rs if "patched_share" in r["metrics"]])
        epochs = "/".join(str(int(r["metrics"]["epoch"][-1])) for r in rs)  # per seed: partial runs show
        rows.append({"agent": label, "seeds": len(rs), "epochs": epochs,
                     "score": fmt(last("score")), "final_mean_q": fmt(last("q_mean")),
                     "max_mean_q": fmt(np.array([np.nanmax(r["metrics"]["q_mean"]) for r in rs])),
                     "q_err_edge": fmt(last("q_err_edge")), "q_err_other": fmt(last("q_err_other")),
                     "edge_share": fmt(last("edge_share_buffer") * 100, 2) + " %",
                     "patched": (fmt(patched * 100, 3) + " %") if len(patched) else "-",
                     "final_state": f"({fmt(last('final_x'))}, {fmt(last('final_y'))})",
                     "_score": last("score"), "_q": last("q_mean"), "_edge": last("edge_share_buffer"),
                     "_qerr_edge": last("q_err_edge"), "_qerr_other": last("q_err_other"),
                     "_alpha": last("alpha"), "_entropy": last("entropy")})
    head = ["agent", "seeds", "epochs", "score", "final_mean_q", "max_mean_q", "q_err_edge", "q_err_other",
            "edge_share", "patched", "final_state"]
    md = "| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n"
    md += "".join("| " + " | ".join(str(r[h]) for h in head) + " |\n" for r in rows)
    return rows, md


OVERESTIMATE_BY = 10.0  # a tenth of the range [0, 1/(1-gamma)] = [0, 100] that true values lie in
LEARNED_SCORE = 50.0  # normalized score (100 = optimal, 0 = random) at which a run counts as having learned


def overestimates(q_err, alpha, entropy, gamma: float = 0.99, by: float = OVERESTIMATE_BY):
    """Whether the estimate minus the true value `q_err` exceeds `by` plus the entropy bonus a soft critic
    adds to the rewards-only true value, ~alpha * H * gamma / (1 - gamma) (13 at a fixed alpha = 0.1 with
    H ~ 1.36; -7 at alpha 0.036 with H ~ -2, where auto alpha ends in runs that learned; median final auto
    alpha over the archive ~9e-3). Signed: with a negative entropy the soft value
    lies below the rewards-only one, so a critic above the latter by less than `by` can still overestimate its
    own (soft) target. Elementwise; NaN errors are False (not shown to)."""
    bonus = np.nan_to_num(np.asarray(alpha) * np.asarray(entropy)) * gamma / (1.0 - gamma)
    return np.asarray(q_err) > by + bonus


def plain_words(rows: list[dict], bound: float = 100.0, by: float = OVERESTIMATE_BY) -> str:
    """What the run showed, derived from the measured numbers (no fixed claims). Overestimation is judged
    against the true values (the Q error at the buffer's next states that are not edge-of-reach, where an
    error at the edge has propagated to), not only by the bound: an edge-seeking critic at 70 where every
    true value is 0 overestimates as much as one past 100 does."""
    def seeds(flags: np.ndarray) -> str:  # a mean over seeds hides a 1-of-2: say how many
        return f" in {int(flags.sum())} of {len(flags)} seeds" if len(flags) > 1 and not flags.all() else ""

    lines = []
    for r in rows:
        score, q = r["_score"].mean(), r["_q"].mean()
        learned = ("learned the task" if score >= LEARNED_SCORE
                   else ("partly learned" if score >= 10 else "did not learn"))
        if len(r["_score"]) > 1:
            n_learned = int((r["_score"] >= LEARNED_SCORE).sum())
            learned = (f"learned the task in {n_learned} of {len(r['_score'])} seeds; per seed "
                       f"{', '.join(f'{v:.1f}' for v in r['_score'])}")
        bounded = (f"its mean Q ({q:.0f}) EXCEEDS the bound {bound:.0f} that no true value can exceed"
                   if q > bound else f"its mean Q ({q:.0f}) stays below the bound {bound:.0f}")
        s = f"- {r['agent']}: normalized score {score:.1f} ({learned}); {bounded}"
        if len(r["_qerr_other"]):
            edge = (f"{r['_qerr_edge'].mean():+.1f} at edge-of-reach next states, " if len(r["_qerr_edge"])
                    else "")
            s += f"; its estimate minus the true value: {edge}{np.nanmean(r['_qerr_other']):+.1f} at the others"
        s += f"; {100 * r['_edge'].mean():.2f} % of buffer next states are edge-of-reach; policy ends near " \
             f"{r['final_state']}."
        lines.append(s)

    def names(agents: list[str]) -> str:
        return ", ".join(agents) if agents else "no agent"

    def over_flags(r):  # per seed; the entropy allowance needs one alpha and entropy per seed
        alpha, entropy = r.get("_alpha", ()), r.get("_entropy", ())
        if len(alpha) != len(r["_qerr_other"]) or len(entropy) != len(r["_qerr_other"]):
            return r["_qerr_other"] > by
        return overestimates(r["_qerr_other"], alpha, entropy, by=by)

    over = [r["agent"] + seeds(over_flags(r)) for r in rows if over_flags(r).any()]
    beyond = [r["agent"] + seeds(r["_q"] > bound) for r in rows if (r["_q"] > bound).any()]
    learned = [r["agent"] + seeds(r["_score"] >= LEARNED_SCORE) for r in rows if (r["_score"] >= LEARNED_SCORE).any()]
    head = (f"In short: {names(over)} overestimated (estimate above the true value by more than {by:.0f}, plus the "
            f"soft critic's entropy bonus, at the buffer's next states); {names(beyond)} went past the bound "
            f"{bound:.0f} that no true value can exceed; {names(learned)} learned the task "
            f"(score >= {LEARNED_SCORE:.0f}).")
    return head + "\n" + "\n".join(lines)


def run_label(spec: dict) -> str:
    """A run's setting in the study tables (its spec.json without the seed)."""
    tags = "".join(label for _, label in GridRunSpec.from_json(spec).variant_tags())
    return (f"{spec['label']} w{spec['hidden']} r{spec['num_rollouts']} G{spec['updates_per_epoch']}"
            f" E{spec['epochs']}{tags}")


def summarize(root: Path) -> str:
    """The results table of every run under `root` (finished or not), from metrics.csv alone, one
    table per study group (`agents.gridworld_study`)."""
    from .gridworld_plots import load_runs
    from .gridworld_study import group_of

    dirs = sorted(d for d in root.iterdir() if (d / "metrics.csv").is_file() and (d / "spec.json").is_file())
    groups: dict[str, list[dict]] = {}
    for d, r in zip(dirs, load_runs(dirs), strict=True):
        r["label"] = run_label(r["spec"])
        groups.setdefault(group_of(d.name), []).append(r)
    return "\n".join(f"#### {g}\n\n{results_table(rs)[1]}" for g, rs in sorted(groups.items()))


def write_report(runs: list[dict], out: Path) -> int:
    """Figures 2-4 per rollout length k and results.md for `runs` (`gridworld_plots.load_runs`) into `out`."""
    from eor_envs.gridworld.core import GridWorldParams

    from .gridworld_plots import figure2, figure3, figure4

    out.mkdir(parents=True, exist_ok=True)
    report, figures = [], []

    def section(r) -> tuple[int, tuple]:
        return r["spec"]["k"], tuple(r["spec"].get("goal", GridWorldParams().goal))

    sections = {section(r) for r in runs}  # the paper's goal first, then the others
    for k, goal in sorted(sections, key=lambda kg: (-kg[0], kg[1] != GridWorldParams().goal, kg[1])):
        ks = [r for r in runs if section(r) == (k, goal)]
        groups: dict[str, list[dict]] = {}
        for r, name in zip(ks, setting_names(ks), strict=True):  # seeds pooled, never two settings
            groups.setdefault(name, []).append(r)
        params = GridWorldParams(goal=goal)
        tag = "" if params == GridWorldParams() else f"_g{goal[0]:g},{goal[1]:g}"
        figures += [f"figure{n}_k{k}{tag}.png" for n in (2, 3, 4)]
        figure2(groups, out / figures[-3], k, params)
        figure3(groups, out / figures[-2])
        figure4(groups, out / figures[-1], k, params)
        rows, md = results_table(ks)
        env = ks[0]["spec"]["env_id"] + ("" if k in (5, 10) else f" with rollout_length={k}, a variant")
        at = "" if not tag else f", goal ({goal[0]:g}, {goal[1]:g})"
        report.append(f"## k = {k} ({env}{at})\n\n{md}\n{plain_words(rows)}\n")
    text = ("# eor reproduce gridworld: results\n\nColumns: normalized score of the final deterministic policy "
            "(100 = optimal, 0 = random); mean Q at buffer inputs (final, and max over training); Q error = "
            "min_j Q_j(s', pi(s')) - Q^pi(s', pi(s')) at edge-of-reach / other buffer next states (last "
            "diagnostic at which the buffer held such states; n/a: never; OraclePatch's critic values there "
            "enter no target, since they are patched); share of buffer next states that are edge-of-reach "
            "(final); share of buffer transitions patched (OraclePatch, mean over epochs); mean final state of "
            "the evaluation episodes (goal (4, 8) unless a section names another).\n\n" + "\n".join(report))
    atomic_write_bytes(out / "results.md", text.encode())
    print("\n" + text)
    print(f"Figures: {', '.join(sorted(figures))} in {out}/")  # this report's, not older calls' left in `out`
    return 0
