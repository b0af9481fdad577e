"""`eor reproduce gridworld`: the edge-of-reach experiment of the paper (sections 5, 7.1; figures
2-4) on the grid world, measured, with figures, a results table and a plain-words summary in
`runs/gridworld/`.

Presets (every number below is a default of the command and printed into the outputs):
  demo   k = 5 variant `eor/GridWorldRolloutK5-v0` (the goal's y = 8 lies outside the 5-step reach
         box), width 64, 50,000 rollouts and 1,000 updates per epoch, 40 epochs, 1 seed: SAC vs
         SAC-OraclePatch vs RAVL (N=3, eta=1). Measured ~7-9, ~7-9 and ~10-13 CPU-s per epoch: 7-13 min
         on 2 free cores (two lanes: RAVL | SAC then OraclePatch); proportionally longer on a busy machine.
  paper  the paper's stated setting k = 10 (`eor/GridWorldRollout-v0`), table 6's 50,000 rollouts
         per epoch, width 256, and the k = 5 variant beside it; 3 seeds, 150 epochs (section 5.2 puts SAC's
         collapse after epoch 160: `--epochs 300` goes past it, docs/gridworld_study.md). Hours on a CPU: measured
         ~1.3 h per SAC run (150 epochs, one free core); SAC-OraclePatch ~2-3x that, RAVL (N=10) ~5.8 h
         beside another run and ~2.5 h alone with --jobs 1 --threads 2 (60 s per epoch on 2 free cores).
  study  every setting of the study (`agents.gridworld_study`), shared between --jobs workers (and
         between sessions: runs are claimed, checkpointed and resumed); prints the grouped table.
Runs resume from their checkpoints (`--no-resume` to start over).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
from pathlib import Path

import numpy as np

from eor_envs.atomic import atomic_write_bytes

from .gridworld import GridRunSpec, run_gridworld
from .study_archive import ARCHIVED, archive_runs

PRESETS: dict[str, dict] = {
    # RAVL (N=3, eta=1): the paper's weight at the cheapest ensemble. It stays bounded for ~20 epochs, its
    # ensemble variance marking the edge-of-reach states (figure 3), then collapses (3 of 3 seeds).
    # The sweep's tuned 2-D weight, eta = 0.01 (it learns at k = 10 in some seeds), does not fix k = 5 either:
    # 2 of 3 seeds never leave mu0 (no edge-of-reach state, an empty figure 3), the third heads for a corner
    # overestimating by ~41 at epoch 40. docs/gridworld_study.md.
    "demo": {"ks": (5,), "seeds": 1, "epochs": 40, "hidden": 64, "num_rollouts": 50_000, "updates": 1000,
             "ravl": (3, 1.0)},
    "paper": {"ks": (10, 5), "seeds": 3, "epochs": 150, "hidden": 256, "num_rollouts": 50_000, "updates": 1000,
              "ravl": (10, 1.0)},
}


def preset_spec(preset: str, agent: str, k: int, seed: int = 0, **overrides) -> GridRunSpec:
    """One run of a preset; `overrides` (GridRunSpec fields, None = the preset's value) replace its numbers."""
    p = PRESETS[preset]
    fields = {"agent": agent, "k": k, "seed": seed, "hidden": p["hidden"], "epochs": p["epochs"],
              "num_rollouts": p["num_rollouts"], "updates_per_epoch": p["updates"]}
    if agent == "ravl":
        fields.update(num_critics=p["ravl"][0], eta=p["ravl"][1])
    fields.update({name: v for name, v in overrides.items() if v is not None})
    return GridRunSpec(**fields)


def build_specs(args) -> list[GridRunSpec]:
    p = PRESETS[args.preset]
    common = {"hidden": args.hidden or None, "epochs": args.epochs or None, "num_rollouts": args.rollouts or None,
              "updates_per_epoch": args.updates or None, "manual_grad": args.manual_grad or None,
              "corl": args.corl or None}
    ravl = {"num_critics": args.ravl_critics or None, "eta": args.ravl_eta}
    given = [f for f, v in (("--ravl-critics", args.ravl_critics), ("--ravl-eta", args.ravl_eta)) if v is not None]
    if given and "ravl" not in args.agents.split(","):
        raise SystemExit(f"{' and '.join(given)}: --agents {args.agents} runs no RAVL, so it would be ignored")
    return [preset_spec(args.preset, agent, k, seed, **common, **(ravl if agent == "ravl" else {}))
            for k in ((args.k,) if args.k else p["ks"]) for agent in args.agents.split(",")
            for seed in range(args.seeds or p["seeds"])]


def _cost(spec: GridRunSpec) -> float:
    """Rough relative CPU cost of a run (critic passes dominate; the diversity term ~doubles them)."""
    return spec.epochs * spec.updates_per_epoch * (1 + spec.num_critics * (2.0 if spec.eta > 0 else 1.0))


def _worker(job):
    from .study_claims import holding

    spec, out, device, resume, threads = job
    with holding(Path(out), spec):  # the study's workers may share these directories (same run names)
        return str(run_gridworld(spec, out, device=device, resume=resume, show_progress=True, threads=threads))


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


@contextlib.contextmanager
def _pool(jobs: int):
    """A spawn Pool of `jobs` processes that `kill PID` of this process takes down with it: SIGTERM's default
    action ends the parent at once and leaves the pool's children training as orphans (a run then has two
    trainers once a new worker takes its claim over); as SystemExit it unwinds through the Pool's exit,
    which terminates them. A terminated child's claim names a dead process, so the next worker takes it."""
    def _exit(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, _exit)
    try:
        with mp.get_context("spawn").Pool(jobs) as pool:
            yield pool
    finally:
        signal.signal(signal.SIGTERM, previous)


def _study_worker(job) -> int:
    from .study_runner import run_worker

    return run_worker(*job)


def _finished_in(args) -> Path | None:
    """The archive whose finished runs the study skips (`--finished-in`; 'none' for no archive)."""
    return None if args.finished_in.lower() == "none" else Path(args.finished_in)


_STUDY_FIXES = ("seeds", "epochs", "k", "hidden", "rollouts", "updates", "ravl_critics", "ravl_eta", "manual_grad",
                "corl", "no_resume")


def run_study(args) -> int:
    # The study's settings are its run list (agents/gridworld_study.py): a flag that would change a run is refused
    # rather than ignored.
    given = [f"--{f.replace('_', '-')}" for f in _STUDY_FIXES if getattr(args, f) not in (None, False)]
    if args.agents != "sac,oracle,ravl":
        given.append("--agents")
    if given:
        raise SystemExit(f"--preset study runs its own list of settings; {', '.join(given)} would be ignored "
                         "(select runs with --only; start a run over by deleting its directory)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"eor reproduce gridworld --preset study: {args.jobs} worker(s) of {args.threads} thread(s) into {out}/ "
          "(see agents/gridworld_study.py)")
    with _pool(args.jobs) as pool:
        trained = pool.map(_study_worker, [(out, args.device, args.only, _finished_in(args), args.threads)]
                           * args.jobs, chunksize=1)
    print(f"trained {sum(trained)} run(s) in this call\n")
    print(summarize(out))
    return 0


def reproduce_gridworld(args) -> int:
    from .gridworld_plots import load_runs

    out = Path(args.out)
    modes = [name for name in ("summarize", "verdicts", "archive", "pending", "probe", "plot") if getattr(args, name)]
    if len(modes) > 1:  # each returns before the next is looked at: a second would be silently ignored
        raise SystemExit(f"--{' and --'.join(modes)} are separate actions: give one")
    reads_out = args.summarize or args.verdicts or args.archive or args.pending
    if reads_out and not args.pending and not out.is_dir():
        raise SystemExit(f"error: no run directory {out} (--out: where the runs to read are)")
    if args.summarize:
        print(summarize(out))
        return 0
    views = [name for name in ("compare", "grid", "findings") if getattr(args, name)]
    if views and not args.verdicts:
        raise SystemExit("--compare, --grid and --findings go with --verdicts (they show verdict counts)")
    if len(views) > 1:
        raise SystemExit(f"--{' and --'.join(views)} are views of --verdicts: give one")
    if args.verdicts:
        from .study_findings import findings_table
        from .study_verdicts import compare_table, grid_tables, verdict_table

        try:
            print(compare_table(out, *args.compare) if args.compare
                  else grid_tables(out) if args.grid else findings_table(out) if args.findings
                  else verdict_table(out))
        except (FileNotFoundError, ValueError) as e:
            raise SystemExit(f"error: {e}") from None
        return 0
    if args.finished and not args.archive:
        raise SystemExit("--finished goes with --archive DIR (it selects the runs to copy)")
    if args.archive:
        names = None
        if args.only:  # study groups or run-name patterns, as for --preset study
            import fnmatch

            from .gridworld_study import study_specs
            from .study_runner import select
            try:
                picked = {s.run_name for _, s in select(study_specs(), args.only)}
            except ValueError:
                picked = set()
            names = {d.name for d in out.iterdir() if d.name in picked
                     or any(fnmatch.fnmatchcase(d.name, p) for p in args.only)}
            if not names:
                raise SystemExit(f"error: --only {' '.join(args.only)} matches no run under {out}/")
        runs = archive_runs(out, Path(args.archive), finished_only=args.finished, names=names)
        print(f"archived {len(runs)} run(s) from {out}/ into {args.archive}/ ({', '.join(ARCHIVED)})")
        return 0
    if args.only:
        if not (args.pending or args.preset == "study"):
            raise SystemExit("--only selects runs of --preset study (or of --pending)")
        from .gridworld_study import study_specs
        from .study_runner import select

        try:
            select(study_specs(), args.only)  # a pattern matching nothing: say so before starting workers
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
    if args.pending:
        from .study_runner import pending_report

        print(pending_report(out, args.only, _finished_in(args), threads=args.threads, jobs=args.jobs))
        return 0
    if args.plot:
        dirs = [Path(d) for d in args.plot]
        if missing := [str(d) for d in dirs if not (d / "spec.json").is_file() or not (d / "metrics.csv").is_file()]:
            raise SystemExit(f"error: not a grid-world run directory (no spec.json/metrics.csv): {', '.join(missing)}")
        if unfinished := [str(d) for d in dirs if not (d / "history.pt").is_file()]:
            raise SystemExit(f"error: no history.pt (written when a run finishes; the figures need its final "
                             f"policy and rollouts): {', '.join(unfinished)}")
        return write_report(load_runs(dirs), Path(args.figures))
    if args.probe:
        from .gridworld_probe import probe_report

        try:
            print("\n\n".join(probe_report(d) for d in args.probe))
        except (FileNotFoundError, ValueError) as e:
            raise SystemExit(f"error: {e}") from None
        return 0
    if args.preset == "study":
        return run_study(args)
    specs = build_specs(args)
    print(f"eor reproduce gridworld --preset {args.preset}: {len(specs)} runs into {out}/ with {args.jobs} "
          f"parallel job(s) of {args.threads} thread(s) each")
    for s in specs:
        print(f"  {s.run_name}: {s.label}, epochs={s.epochs}, rollouts/epoch={s.num_rollouts}, "
              f"updates/epoch={s.updates_per_epoch}, width={s.hidden}x{s.layers}")
    # Longest runs first, so that with 2 workers the two lanes finish close together.
    jobs = [(s, out, args.device, not args.no_resume, args.threads) for s in sorted(specs, key=_cost, reverse=True)]
    if args.jobs > 1 and len(jobs) > 1:
        with _pool(min(args.jobs, len(jobs))) as pool:
            dirs = pool.map(_worker, jobs, chunksize=1)
    else:
        dirs = [_worker(j) for j in jobs]
    return write_report(load_runs([Path(d) for d in dirs]), out)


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
