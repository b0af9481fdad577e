"""Atomic checkpoints: the object is written to a temporary file in the same directory and then
renamed over the target, so a run killed mid-write never leaves a truncated checkpoint."""

from __future__ import annotations

import errno
import os
import pickle
import struct
import zipfile
from dataclasses import MISSING, fields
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


# What torch.load raises on a file that is truncated, not torch's, or has a flipped byte (a bad UTF-8 string, a
# garbled opcode or length). Not here, so raised as they are: MemoryError, OSError (a disk or permission error)
# and ImportError/AttributeError (code that changed since the save): the file is intact, and starting over
# would throw a good checkpoint away.
DAMAGE = (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, KeyError, IndexError,
          TypeError, struct.error)


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu", expect: str | None = None,
                    resume_hint: bool = True):
    """Load what `save_checkpoint` wrote. Checkpoints hold numpy RNG states, hence weights_only=False:
    load only checkpoints you wrote yourself. `expect`: the key the checkpoint must hold (e.g. "mbpo"), so that
    another kind of file (a policy.pt copied over a checkpoint.pt) is named as such, not met as a KeyError.
    `resume_hint`: a damaged run checkpoint's message says how to start the run over (training commands)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    hint = ("; rerun with --no-resume (resume=False) to start the run over"
            if resume_hint and path.name == "checkpoint.pt" else "")
    try:
        try:
            obj = torch.load(path, map_location=map_location, weights_only=False)
        except OSError as err:  # torch's zip reader seeks past the end of a truncated small file: EINVAL
            if err.errno != errno.EINVAL:
                raise
            raise EOFError(f"truncated ({err})") from err
    except DAMAGE as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{path} is damaged and cannot be loaded ({type(err).__name__}: {first}){hint}") from err
    if expect is not None and not (isinstance(obj, dict) and expect in obj):
        found = f"keys {sorted(map(str, obj))}" if isinstance(obj, dict) else type(obj).__name__
        raise ValueError(f"{path} is not a run checkpoint (no {expect!r} in it; it holds {found}){hint}")
    return obj


def config_changes(saved: dict, current, ignore: tuple[str, ...] = ()) -> list[str]:
    """The fields of the dataclass `current` whose value differs from the `asdict` copy `saved` (a field the copy
    lacks, added since it was saved, counts as its default), as 'name (checkpoint X, now Y)'."""
    changes = []
    for f in fields(current):
        if f.name in ignore:
            continue
        old = saved.get(f.name, f.default if f.default is not MISSING else None)
        new = getattr(current, f.name)
        if old != new and not (isinstance(old, list) and tuple(old) == new):
            changes.append(f"{f.name} (checkpoint {old!r}, now {new!r})")
    return changes


def refuse_config_changes(what: str, saved: dict, current, ignore: tuple[str, ...] = ()) -> None:
    """ValueError naming the changed fields if a checkpoint's `what` config differs from this run's: resuming
    would continue a run that is not the one asked for (Adam would even keep the old learning rate)."""
    changes = config_changes(saved, current, ignore)
    if changes:
        raise ValueError(f"the checkpoint's {what} differs from this run's: {', '.join(changes)}; resume with the "
                         "same settings, or start over (--no-resume / resume=False)")
