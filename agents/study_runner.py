"""Running the study (`agents.gridworld_study`) with any number of workers: `select` picks runs by group or
run-name pattern, `run_worker` trains claimed runs until none is left (`agents.study_claims` keeps two workers
off one run), `pending_report` lists what a worker would still train (`eor reproduce gridworld --pending`)."""

from __future__ import annotations

import csv
import fnmatch
import statistics
from collections.abc import Sequence
from pathlib import Path

from eor_envs.atomic import read_json

from .gridworld import GridRunSpec, run_gridworld
from .gridworld_study import study_specs
from .study_claims import claim_alive, claim_next, epochs_done, is_archived, is_finished, release


def select(specs: list[tuple[str, GridRunSpec]], only: Sequence[str] = ()) -> list[tuple[str, GridRunSpec]]:
    """The (group, spec) pairs whose group or run name matches any of the shell patterns in `only` (all of
    them when `only` is empty), in study order: `--only 'alpha' --only '*_ret50'` runs just those."""
    if not only:
        return specs
    picked = [(g, s) for g, s in specs if any(fnmatch.fnmatchcase(g, p) or fnmatch.fnmatchcase(s.run_name, p)
                                              for p in only)]
    if not picked:
        groups = sorted({g for g, _ in specs})
        raise ValueError(f"--only {' '.join(only)} matches no study run (groups: {', '.join(groups)}; or a "
                         f"run-name pattern such as 'ravl_k10_*_ret50')")
    return picked


def run_worker(out: str | Path, device: str = "cpu", only: Sequence[str] = (),
               finished_in: str | Path | None = None, threads: int = 1) -> int:
    """Train claimed study runs (those matching `only`, see `select`) until none is left; returns how many
    this worker trained. Runs finished in the archive `finished_in` (an `--archive` copy such as
    results/gridworld) count as finished: a machine whose runs/ was lost does not train them again. Each run
    uses `threads` torch threads."""
    out = Path(out)
    specs = [s for _, s in select(study_specs(), only)  # the seed-0 main-k5 runs are the demo's (`make demo`)
             if not is_archived(finished_in, s)]
    done = 0
    while (spec := claim_next(out, specs)) is not None:
        try:
            run_gridworld(spec, out, device=device, show_progress=True, threads=threads)
            done += 1
        finally:
            release(out, spec)
    return done


def pending_report(out: str | Path, only: Sequence[str] = (), finished_in: str | Path | None = None,
                   threads: int = 1, jobs: int = 2) -> str:
    """The study runs a worker would still train (those matching `only`, see `select`; runs finished in
    `finished_in` excluded, as `run_worker` skips them), in the order it claims them: what a session
    starting workers is about to spend its cores on (`--pending`). A run the archive holds only part of is
    listed with the archive's epochs: an archive keeps no checkpoint, so the run starts over. The time estimate
    is for `jobs` workers of `threads` torch threads each (`estimate_line`)."""
    out, specs = Path(out), select(study_specs(), only)
    rows, archived, left = [], 0, {}
    for group, spec in specs:
        run_dir = out / spec.run_name
        if is_finished(run_dir, spec):
            continue
        if is_archived(finished_in, spec):
            archived += 1
            continue
        claim = run_dir / "claim"
        state = "running" if claim.exists() and claim_alive(claim) else "waiting"
        done = epochs_done(run_dir)
        part = epochs_done(Path(finished_in) / spec.run_name) if finished_in is not None else 0
        note = f"  (archived: {part} epochs, no checkpoint)" if part > done else ""
        rows.append(f"{len(rows) + 1:>3}  {group:<11} {done:>3}/{spec.epochs:<3} {state:<8} "
                    f"{spec.run_name}{note}")
        left[spec] = max(0, spec.epochs - done)
    total = len(specs)
    where = f"{out}/" + (f" or archived in {finished_in}/" if finished_in is not None else "")
    head = f"{len(rows)} of {total} study runs not finished under {where} (claim order; epochs done/total):"
    tail = [f"({archived} finished in the archive {finished_in}/ are not listed)"] if archived else []
    tail += [estimate_line(left, finished_in, threads, jobs)] if finished_in is not None and left else []
    return "\n".join([head, *rows, *tail]) if rows else f"all {total} study runs under {where} are finished"


def _cost_keys(spec: GridRunSpec) -> tuple[tuple, tuple]:
    """What sets a run's seconds per epoch: closely (the buffer's size and the patch mode too), and roughly."""
    rough = (spec.agent, spec.hidden, spec.num_critics, spec.num_rollouts, spec.updates_per_epoch)
    return rough + (spec.k, spec.buffer_retain_epochs, spec.soft_patch, spec.bf16), rough


def run_threads(record: dict) -> int | None:
    """The torch threads a run's epochs were all computed with, from its spec.json (`computed_with`, or the
    one `threads` of a file from before it); None when they were several or the run was not on the CPU. A
    file with neither predates the setting, when every run used one thread (`run_gridworld`'s default)."""
    starts = record.get("computed_with") or [{"device": record.get("device", "cpu"),
                                              "threads": record.get("threads", 1)}]
    kinds = {(s.get("device"), s.get("threads")) for s in starts}
    if len(kinds) != 1:
        return None
    device, threads = kinds.pop()
    return threads if device == "cpu" else None


def epoch_seconds(archive: Path, threads: int = 1) -> dict[tuple, float]:
    """Median wall seconds per epoch of the archived runs computed with `threads` torch threads on the CPU,
    under both of `_cost_keys` (the median over runs of each run's median epoch; wall_s is cumulative and
    restarts at a resume, so only rises count). Runs with another thread count are left out: it sets an epoch's
    time (--preset paper's RAVL: 60 s at 2 threads alone on 2 cores, ~140 s at 1 beside a second worker)."""
    per_key: dict[tuple, list[float]] = {}
    for d in sorted(archive.iterdir()) if archive.is_dir() else ():
        try:
            record = read_json(d / "spec.json")
            spec = GridRunSpec.from_json(record)
            if run_threads(record) != threads:
                continue
            with open(d / "metrics.csv", newline="") as f:
                wall = [float(r["wall_s"]) for r in csv.DictReader(f)]
        except (OSError, KeyError, ValueError, TypeError, AttributeError):
            continue  # not a run with timings: nothing to learn from it
        steps = [b - a for a, b in zip([0.0, *wall[:-1]], wall, strict=True) if b > a]
        for key in _cost_keys(spec) if steps else ():
            per_key.setdefault(key, []).append(statistics.median(steps))
    return {key: statistics.median(v) for key, v in per_key.items()}


def estimate_line(left: dict[GridRunSpec, int], archive: str | Path, threads: int = 1, jobs: int = 2) -> str:
    """How long the pending runs' epochs left (`left`) take one after another, and at least with `jobs`
    workers, at `threads` torch threads per run, from like archived runs computed with as many threads."""
    seconds = epoch_seconds(Path(archive), threads)
    known, unknown, longest = 0.0, 0, 0.0
    for spec, epochs in left.items():
        close, rough = _cost_keys(spec)
        per_epoch = seconds.get(close, seconds.get(rough))
        known += epochs * per_epoch if per_epoch is not None else 0.0
        longest = max(longest, epochs * per_epoch if per_epoch is not None else 0.0)
        unknown += per_epoch is None
    if not known:
        return (f"(no time estimate: no archived run in {archive}/ made with {threads} thread(s) is like "
                f"these)" if unknown
                else "(no epochs left to train: the runs only need their final files written)")
    note = f"; {unknown} run(s) with no like archived run not counted" if unknown else ""
    # several workers cannot finish before the longest single run does
    work = "one-core work" if threads == 1 else f"work one run after another at {threads} threads"
    return (f"(estimated {known / 3600:.1f} h of {work}, at least {max(known / jobs, longest) / 3600:.1f} h "
            f"with {jobs} worker{'s' * (jobs != 1)}, from the per-epoch times of like runs in {archive}/ made "
            f"with {threads} thread(s), which depend on the host and its load{note})")
