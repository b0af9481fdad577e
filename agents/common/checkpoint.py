"""Atomic checkpoints: the object is written to a temporary file in the same directory and then
renamed over the target, so a run killed mid-write never leaves a truncated checkpoint."""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path

import torch

from eor_envs.atomic import atomic_torch_save


def save_checkpoint(path: str | os.PathLike, obj) -> Path:
    """torch.save `obj` to `path` atomically (temp file + os.replace). Returns the path."""
    return atomic_torch_save(obj, path)


def remove_outputs(run_dir: str | os.PathLike, *names: str) -> None:
    """Delete a run directory's earlier outputs before it starts over (`--no-resume`): a checkpoint left
    behind would be resumed by the next plain run, and a finished run's files would pass for this one's."""
    for name in names:
        (Path(run_dir) / name).unlink(missing_ok=True)


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu"):
    """Load what `save_checkpoint` wrote. Checkpoints hold numpy RNG states, hence weights_only=False:
    load only checkpoints you wrote yourself."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=False)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile) as err:  # truncated or not torch's
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        hint = "; rerun with --no-resume to start the run over" if path.name == "checkpoint.pt" else ""
        raise ValueError(f"{path} is damaged and cannot be loaded ({first}){hint}") from err
