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

from eor_envs.cli import refuse_unused

from .gridworld import GridRunSpec, run_gridworld
from .gridworld_report import summarize, write_report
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
    from .study_claims import holding, is_finished

    spec, out, device, resume, threads = job
    if resume and is_finished(Path(out) / spec.run_name, spec):  # as the study's workers: trained this far or
        return str(Path(out) / spec.run_name)  # further (a run continued past the preset's epochs is not cut back)
    with holding(Path(out), spec):  # the study's workers may share these directories (same run names)
        return str(run_gridworld(spec, out, device=device, resume=resume, show_progress=True, threads=threads))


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
# The flags each action reads (eor_envs.cli.refuse_unused): one given to an action that does not read it is refused.
_TRAINS = ("preset", "agents", "jobs", "threads", "device", "out", *_STUDY_FIXES)
READS = {"summarize": ("out",), "verdicts": ("out", "compare", "grid", "findings"),
         "archive": ("out", "finished", "only"), "pending": ("out", "only", "finished_in", "threads", "jobs"),
         "probe": (), "plot": ("figures",), "study": (*_TRAINS, "only", "finished_in"), "preset": _TRAINS}


def run_study(args) -> int:  # (its flags checked by check_flags)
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


def check_flags(args) -> None:
    """SystemExit naming two actions at once, or a flag the chosen action does not read (before any work)."""
    modes = [name for name in ("summarize", "verdicts", "archive", "pending", "probe", "plot") if getattr(args, name)]
    if len(modes) > 1:  # each returns before the next is looked at: a second would be silently ignored
        raise SystemExit(f"--{' and --'.join(modes)} are separate actions: give one")
    views = [name for name in ("compare", "grid", "findings") if getattr(args, name)]
    if views and not args.verdicts:
        raise SystemExit("--compare, --grid and --findings go with --verdicts (they show verdict counts)")
    if len(views) > 1:
        raise SystemExit(f"--{' and --'.join(views)} are views of --verdicts: give one")
    if args.finished and not args.archive:
        raise SystemExit("--finished goes with --archive DIR (it selects the runs to copy)")
    if args.only and not (args.pending or args.archive or args.preset == "study"):
        raise SystemExit("--only selects runs of --preset study (or of --pending or --archive)")
    action = modes[0] if modes else "study" if args.preset == "study" else "preset"
    if action == "study":
        # The study's settings are its run list (agents/gridworld_study.py): a flag that would change a run is
        # refused rather than ignored.
        given = [f"--{f.replace('_', '-')}" for f in _STUDY_FIXES if getattr(args, f) not in (None, False)]
        if args.agents != "sac,oracle,ravl":
            given.append("--agents")
        if given:
            raise SystemExit(f"--preset study runs its own list of settings; {', '.join(given)} would be ignored "
                             "(select runs with --only; start a run over by deleting its directory)")
    reads = READS[action] + (("preset",) if action == "pending" and args.preset == "study" else ())  # its runs'
    refuse_unused(args, f"--{action}" if modes else f"--preset {args.preset}", reads)


def reproduce_gridworld(args) -> int:
    from .gridworld_plots import load_runs

    out = Path(args.out)
    check_flags(args)
    reads_out = args.summarize or args.verdicts or args.archive or args.pending
    if reads_out and not args.pending and not out.is_dir():
        raise SystemExit(f"error: no run directory {out} (--out: where the runs to read are)")
    if args.summarize:
        print(summarize(out))
        return 0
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
