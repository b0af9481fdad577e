"""Sharing study runs between workers (and sessions): a run is claimed by an exclusive `claim` file in its
directory naming the claiming process and host; a claim whose process is gone is taken over; a run counts as
finished when its history.pt exists and metrics.csv has all its epochs (in the run directory, or in an archive
such as results/gridworld)."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

from .gridworld import GridRunSpec


def epochs_done(run_dir: Path) -> int:
    metrics = run_dir / "metrics.csv"
    return len(metrics.read_text().strip().splitlines()) - 1 if metrics.is_file() else 0


def is_finished(run_dir: Path, spec: GridRunSpec) -> bool:
    return (run_dir / "history.pt").is_file() and epochs_done(run_dir) >= spec.epochs


def is_archived(finished_in: str | Path | None, spec: GridRunSpec) -> bool:
    return finished_in is not None and is_finished(Path(finished_in) / spec.run_name, spec)


def claim_alive(claim: Path) -> bool:
    try:
        owner = json.loads(claim.read_text())
    except (OSError, ValueError):
        return False
    if owner.get("host") != socket.gethostname():
        return True  # another machine's claim: respect it
    try:
        os.kill(int(owner["pid"]), 0)
    except (ProcessLookupError, ValueError, KeyError):
        return False
    except PermissionError:
        return True
    return True


def claim_next(out: Path, specs: list[GridRunSpec]) -> GridRunSpec | None:
    """Claim the first spec that is neither finished nor claimed by a live process."""
    for spec in specs:
        run_dir = out / spec.run_name
        if is_finished(run_dir, spec):
            continue
        run_dir.mkdir(parents=True, exist_ok=True)
        claim = run_dir / "claim"
        if claim.exists():
            if claim_alive(claim):
                continue
            claim.unlink(missing_ok=True)  # stale: its process is gone
        try:
            fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            continue  # another worker won the race
        with os.fdopen(fd, "w") as f:
            json.dump({"pid": os.getpid(), "host": socket.gethostname()}, f)
        return spec
    return None


def release(out: Path, spec: GridRunSpec) -> None:
    (out / spec.run_name / "claim").unlink(missing_ok=True)
