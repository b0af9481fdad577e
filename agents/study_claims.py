"""Sharing study runs between workers (and sessions): a run is claimed by a `claim` file in its directory
naming the claiming process (pid, host, boot id and the process's start time); a claim whose process is gone
is taken over; a run counts as finished when its history.pt exists and metrics.csv has all its epochs (in the
run directory, or in an archive such as results/gridworld).

Every claim, take-over and release happens under one lock per output directory (`flock` on `.claims.lock`),
so two workers never win the same run, a claim is never seen half-written (it is written to a temp file and
renamed), and a worker releases only its own claim. The boot id and start time make a claim of a dead process
stale even when its pid has been reused (after a reboot, or by an unrelated process)."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

from eor_envs.atomic import directory_lock

from .gridworld import GridRunSpec


def epochs_done(run_dir: Path) -> int:
    metrics = run_dir / "metrics.csv"
    return max(0, len(metrics.read_text().strip().splitlines()) - 1) if metrics.is_file() else 0


def is_finished(run_dir: Path, spec: GridRunSpec) -> bool:
    # history.pt is the last file a finished run writes and is deleted when a run (re)starts training.
    return (run_dir / "history.pt").is_file() and epochs_done(run_dir) >= spec.epochs


def is_archived(finished_in: str | Path | None, spec: GridRunSpec) -> bool:
    return finished_in is not None and is_finished(Path(finished_in) / spec.run_name, spec)


# ----------------------------------------------------------------------------- who owns a claim
def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def _start_ticks(pid: int) -> int | None:
    """The process's start time (clock ticks since boot; field 22 of /proc/PID/stat), None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])  # fields after "(comm)" start at field 3


def _me() -> dict:
    return {"pid": os.getpid(), "host": socket.gethostname(), "boot_id": _boot_id(),
            "start_ticks": _start_ticks(os.getpid())}


def _owner(claim: Path) -> dict | None:
    try:
        owner = json.loads(claim.read_text())
    except (OSError, ValueError):
        return None
    pid = owner.get("pid") if isinstance(owner, dict) else None
    return owner if isinstance(pid, int) and not isinstance(pid, bool) and pid > 0 else None


def claim_alive(claim: Path) -> bool:
    """Whether the claim's process still runs. An unreadable or malformed claim is stale (claims are written
    whole under the lock); another host's claim is respected."""
    owner = _owner(claim)
    if owner is None:
        return False
    if owner.get("host") != socket.gethostname():
        return True  # another machine's claim: respect it
    if owner.get("boot_id") is not None and owner["boot_id"] != _boot_id():
        return False  # made before this machine (re)booted
    pid = owner["pid"]
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # alive, someone else's
    started = owner.get("start_ticks")
    return started is None or _start_ticks(pid) in (None, started)  # a reused pid started at another time


def _is_mine(claim: Path) -> bool:
    owner, me = _owner(claim), _me()
    return owner is not None and all(owner.get(k) == me[k] for k in ("pid", "host", "boot_id"))


# ----------------------------------------------------------------------------- claiming
def _write_claim(claim: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=claim.parent, prefix=".claim-")
    with os.fdopen(fd, "w") as f:
        json.dump(_me(), f)
    os.chmod(tmp, 0o644)
    os.replace(tmp, claim)


def try_claim(out: Path, spec: GridRunSpec) -> bool:
    """Claim `spec`'s run unless a live process holds it or it is finished (checked under the lock, so a run
    another worker just finished is not trained again)."""
    run_dir = out / spec.run_name
    with directory_lock(out):  # held for milliseconds; the archivers take the same lock
        claim = run_dir / "claim"
        if is_finished(run_dir, spec) or (claim.exists() and claim_alive(claim)):
            return False
        run_dir.mkdir(parents=True, exist_ok=True)
        _write_claim(claim)  # replaces a stale claim in one rename
        return True


def claim_next(out: Path, specs: list[GridRunSpec]) -> GridRunSpec | None:
    """Claim the first spec that is neither finished nor claimed by a live process."""
    return next((spec for spec in specs if try_claim(out, spec)), None)


def release(out: Path, spec: GridRunSpec) -> None:
    """Drop this process's claim on `spec` (another process's claim is left alone), and the run's directory if
    nothing else is in it: a start refused before it wrote anything (a bad --device) leaves no empty run behind."""
    claim = out / spec.run_name / "claim"
    with directory_lock(out):
        if _is_mine(claim):
            claim.unlink(missing_ok=True)
            with contextlib.suppress(OSError):  # not empty (or gone): kept
                claim.parent.rmdir()


@contextlib.contextmanager
def holding(out: Path, spec: GridRunSpec) -> Iterator[None]:
    """Train `spec` outside the study's workers (`--preset paper`, `make demo`) without sharing its directory
    with one: claim it for the duration, or refuse if a live worker holds it."""
    run_dir, claim = out / spec.run_name, out / spec.run_name / "claim"
    with directory_lock(out):
        if claim.exists() and claim_alive(claim) and not _is_mine(claim):
            raise RuntimeError(f"{run_dir} is being trained by another process ({claim.read_text().strip()}); "
                               "wait for it or stop it")
        run_dir.mkdir(parents=True, exist_ok=True)
        _write_claim(claim)
    try:
        yield
    finally:
        release(out, spec)
