"""The study's archive (`eor reproduce gridworld --archive DIR [--finished]`): what of each run is kept (not the
checkpoint, which holds the whole buffer), copied one whole run directory at a time."""

from __future__ import annotations

from pathlib import Path

from eor_envs.atomic import atomic_replace_dir, directory_lock, read_json

from .gridworld import GridRunSpec

ARCHIVED = ("spec.json", "metrics.csv", "history.pt", "policy.pt", "critics.pt")  # ~250 KB a run at width 64


def archive_runs(src: Path, dst: Path, finished_only: bool = False, names: set[str] | None = None) -> list[str]:
    """Copy what `--summarize`, the figures and `eor evaluate` need of every run under `src` (not the
    checkpoint, which holds the whole buffer) to `dst/<run>/`, each file written atomically; returns the
    runs copied. `results/gridworld/` in the repository is such an archive: run directories are
    git-ignored, so without it a fresh checkout would lose every measured number behind the docs' tables.
    finished_only: skip runs short of their planned epochs and runs a live worker has claimed (a study
    worker's directory while it trains), so archiving beside running workers copies only what is done.
    names: only these run directories (`--archive ... --only PATTERN`); None: all."""
    from .study_claims import claim_alive, is_finished

    src, dst = Path(src), Path(dst)
    if dst.resolve() == src.resolve():
        raise ValueError(f"the archive {dst} is the run directory {src} itself: archiving there would replace "
                         "each run by its copy without checkpoint.pt; give another --archive directory")
    chosen = []
    with directory_lock(dst):  # one archiver at a time per archive (their swaps share .archive-tmp/)
        for d in sorted(p for p in src.iterdir()
                        if (p / "metrics.csv").is_file() and (p / "spec.json").is_file()
                        and (names is None or p.name in names)):
            spec = GridRunSpec.from_json(read_json(d / "spec.json"))
            finished = is_finished(d, spec) and not ((d / "claim").exists() and claim_alive(d / "claim"))
            if finished_only and not finished:
                continue
            if not finished and _finished_copy(dst / d.name):
                continue  # never replace a finished copy by a run that has started over or is still training
            files = {name: (d / name).read_bytes() for name in ARCHIVED if (d / name).is_file()}
            check_loadable(d, files)
            chosen.append((d.name, files))
        for name, files in chosen:  # only once every run passed: a damaged one stops the archive before a copy
            atomic_replace_dir(dst / name, files)
    return [name for name, _ in chosen]


def check_loadable(run_dir: Path, files: dict[str, bytes]) -> None:
    """Raise ValueError naming the file if any of a run's files (name -> bytes) cannot be read back: an archived
    run counts as finished (`--finished-in`), so a damaged copy would never be trained again."""
    from .common.checkpoint import load_checkpoint
    from .gridworld_plots import read_metrics

    read_metrics(run_dir, ("epoch", "score", "q_mean"))
    for name in files:
        if name.endswith(".pt"):
            load_checkpoint(run_dir / name)  # raises ValueError naming a damaged file


def _finished_copy(run_dir: Path) -> bool:
    """Whether an archived run dir is finished by its own spec.json (a run continued to more epochs shares its
    name and has rewritten its spec in the source)."""
    from .study_claims import is_finished

    try:
        return is_finished(run_dir, GridRunSpec.from_json(read_json(run_dir / "spec.json")))
    except (OSError, ValueError, TypeError):
        return False
