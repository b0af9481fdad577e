"""Atomic file writes, defined once for the whole project (checkpoints, models, manifests, submissions).

A file is written to a temporary sibling and renamed over the target with `os.replace`, which is atomic
on POSIX within one filesystem: a reader, or a run killed mid-write, sees the old file or the new one,
never half of one.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on normal exit it replaces `path`, on error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the mode open() would
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def check_output_path(path: str | os.PathLike | None, flag: str) -> None:
    """Refuse an output path the final write could not use (empty, a directory, under a file) before the work
    that fills it, not after: ValueError naming `flag`. None (no output asked for) passes."""
    if path is None:
        return
    if os.fspath(path) == "":
        raise ValueError(f"{flag} is empty; give a file path")
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory; give a file path")
    blocking = file_in_the_way(path.parent)
    if blocking is not None:
        raise ValueError(f"{flag} {path}: {blocking} is a file, not a directory")


def file_in_the_way(directory: str | os.PathLike) -> Path | None:
    """The existing non-directory at `directory` or above it, which would stop `mkdir(parents=True)`; else None."""
    directory = Path(directory)
    return next((p for p in (directory, *directory.parents) if p.exists() and not p.is_dir()), None)


def read_json(path: str | os.PathLike, **load_kwargs):
    """json.loads of the file at `path`; a file that is not valid JSON raises ValueError naming the file (a bare
    JSONDecodeError names only a line and column, useless among hundreds of run directories)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"), **load_kwargs)
    except UnicodeDecodeError as err:
        raise ValueError(f"{path} is not valid JSON (not UTF-8 text: {err.reason})") from err
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not valid JSON ({err})") from err


def atomic_write_json(path: str | os.PathLike, obj, **dump_kwargs) -> Path:
    dump_kwargs.setdefault("indent", 2)
    return atomic_write_text(path, json.dumps(obj, **dump_kwargs) + "\n")


def atomic_torch_save(obj, path: str | os.PathLike) -> Path:
    """`torch.save(obj)` to `path` atomically and flushed to disk before the rename, as atomic_write_bytes
    (torch imported only here, lazily)."""
    import torch

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


LOCK_NAME = ".claims.lock"  # git-ignored; the grid study's workers and both run archivers lock this file


@contextmanager
def directory_lock(directory: str | os.PathLike) -> Iterator[None]:
    """Exclusive access to `directory` among processes that take this lock (`flock` on its LOCK_NAME file; made
    with the directory if it is missing): the grid study's claims, and each archiver's swaps, which share
    `.archive-tmp/`."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / LOCK_NAME, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def atomic_replace_dir(target: str | os.PathLike, files: dict[str, bytes]) -> None:
    """Make `target` hold exactly `files`, all at once: written into a temp directory, then renamed into place
    (the old copy is renamed aside first and removed after), so a crash leaves the old or the new copy, never a
    mix. The temp directory `.archive-tmp/` holds no metrics.csv of its own, so readers of an archive skip it
    (the run archives: agents.study_archive, agents.offline_archive)."""
    target = Path(target)
    work = target.parent / ".archive-tmp"
    work.mkdir(parents=True, exist_ok=True)
    old = work / f"{target.name}.old"
    if old.is_dir() and not target.exists():  # a crash between the two renames below: put the old copy back
        os.rename(old, target)
    tmp = Path(tempfile.mkdtemp(dir=work, prefix=f"{target.name}.new-"))
    try:
        os.chmod(tmp, 0o755)  # (mkdtemp makes it 0700)
        for name, data in files.items():
            atomic_write_bytes(tmp / name, data)
        shutil.rmtree(old, ignore_errors=True)
        if target.exists():
            os.rename(target, old)
        try:
            os.rename(tmp, target)
        except OSError:
            if old.is_dir():
                os.rename(old, target)
            raise
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        with contextlib.suppress(OSError):
            work.rmdir()  # gone when empty
