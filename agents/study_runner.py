"""Running the study (`agents.gridworld_study`) with any number of workers: `select` picks runs by group or
run-name pattern, `run_worker` trains claimed runs until none is left (`agents.study_claims` keeps two workers
off one run), `pending_report` lists what a worker would still train (`eor reproduce gridworld --pending`)."""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from pathlib import Path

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


def pending_report(out: str | Path, only: Sequence[str] = (), finished_in: str | Path | None = None) -> str:
    """The study runs a worker would still train (those matching `only`, see `select`; runs finished in
    `finished_in` excluded, as `run_worker` skips them), in the order it claims them: what a session
    starting workers is about to spend its cores on (`--pending`). A run the archive holds only part of is
    listed with the archive's epochs: an archive keeps no checkpoint, so the run starts over."""
    out, specs = Path(out), select(study_specs(), only)
    rows, archived = [], 0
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
    total = len(specs)
    where = f"{out}/" + (f" or archived in {finished_in}/" if finished_in is not None else "")
    head = f"{len(rows)} of {total} study runs not finished under {where} (claim order; epochs done/total):"
    tail = [f"({archived} finished in the archive {finished_in}/ are not listed)"] if archived else []
    return "\n".join([head, *rows, *tail]) if rows else f"all {total} study runs under {where} are finished"
