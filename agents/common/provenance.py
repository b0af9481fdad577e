"""How a run was computed, recorded with each start of it in its spec.json (`computed_with`).

A run's spec says what it is; this says what made it: the device and torch threads (RAVL's last bits depend on the
thread count), the code (the git commit of the checkout, `+dirty` with uncommitted changes to tracked files, or the
installed eor version outside a checkout) and the CPU (the grid study found the same spec gives other bits on
another CPU kind). A run resumed under other code or on another machine lists each start that differs, so an
archived run names the commits behind its numbers (a submission's `code_version`, for one).
"""

from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[2]  # the repository root when eor runs from a checkout


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_CHECKOUT), *args], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@lru_cache(maxsize=1)
def code_version() -> str:
    """"git:<40-hex commit>" (with "+dirty" when tracked files differ from it) in a checkout of eor; else
    "eor <version>" of the installed package."""
    commit = _git("rev-parse", "--verify", "HEAD") if (_CHECKOUT / ".git").exists() else None
    if commit:
        dirty = _git("status", "--porcelain", "--untracked-files=no")
        return f"git:{commit}{'+dirty' if dirty else ''}"
    from eor_envs import __version__

    return f"eor {__version__}"


def start_record(device: str, threads: int) -> dict:
    """What one start of a run is computed with: {"device", "threads", "code", "cpu"}."""
    from eor_envs.hardware import cpu_description

    cpu = cpu_description()
    return {"device": str(device), "threads": int(threads), "code": code_version(),
            "cpu": f"{cpu['cpu']} ({cpu['isa']})"}


def with_start(earlier: list[dict], device: str, threads: int) -> list[dict]:
    """`earlier` starts (from the run's spec.json; [] for a run started over) and this one, unless an equal start
    is listed already."""
    now = start_record(device, threads)
    return list(earlier) + ([] if now in earlier else [now])
