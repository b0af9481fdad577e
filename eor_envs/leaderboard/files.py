"""The submissions directory: one file per (track, dataset, algorithm) cell, named from its content, each
loaded through the schema's validator (`schema`)."""

from __future__ import annotations

import os
import re
from pathlib import Path

from .schema import parse_submission, validate_submission

FILE_NAME = re.compile(r"[a-z0-9-]+__[a-z0-9-]+__[a-z0-9-]+\.json")


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "x"


def file_name(sub: dict) -> str:
    """The one sanitized file name of a submission's cell: `<track>__<dataset>__<algorithm>.json`."""
    dataset = "mu0" if sub["dataset_id"] is None else slug(sub["dataset_id"].removeprefix("eor/"))
    return f"{sub['track']}__{dataset}__{slug(sub['algorithm'])}.json"


def load_submissions(directory: str | os.PathLike, strict_reference: bool = False) -> list[dict]:
    """Every submission in `directory`, validated, in file-name order (dot files and README.md skipped)."""
    directory = Path(directory)
    if not directory.is_dir():
        where = "" if directory.is_absolute() else f" (relative to {Path.cwd()}: run from the repository's root)"
        raise ValueError(f"no submissions directory at {directory}{where}")
    pairs = [(path, load_submission_file(path, strict_reference)) for path in submission_paths(directory)]
    if problems := spelling_conflicts(pairs):
        raise ValueError(problems[0])
    return [sub for _, sub in pairs]


def spelling_conflicts(pairs: list[tuple[Path, dict]]) -> list[str]:
    """One column per algorithm: a name spelled two ways (e.g. 'RAVL' and 'ravl') would split it. The message
    of each (path, submission) whose algorithm an earlier one spells otherwise."""
    spelled, problems = {}, []
    for path, sub in pairs:
        other = spelled.setdefault(slug(sub["algorithm"]), sub["algorithm"])
        if other != sub["algorithm"]:
            problems.append(f"{path}: algorithm {sub['algorithm']!r} is spelled {other!r} in another submission")
    return problems


def submission_paths(directory: Path) -> list[Path]:
    """Every entry of a submissions directory that must be a submission (dot files and README.md skipped)."""
    return [Path(directory) / name for name in sorted(os.listdir(directory))
            if not name.startswith(".") and name != "README.md"]


def load_submission_file(path: Path, strict_reference: bool, require_name: bool = True) -> dict:
    """One submission file, checked as a leaderboard entry: a regular file named after its content.
    `require_name=False` checks a draft's content alone (`eor leaderboard validate` on a file outside the
    submissions directory, whose name the build never sees)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ValueError(f"{path}: no such file")
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"{path}: submissions must be regular files (no links or folders)")
    rule = "file name must match <track>__<dataset>__<algorithm>.json in [a-z0-9-]"
    if require_name and not path.name.endswith(".json"):
        raise ValueError(f"{path}: {rule}")
    # a draft's name is often wrong while its content is what needs fixing: the content is checked either way and
    # a wrong name is reported with it, not instead of it
    bad_name = "" if not require_name or FILE_NAME.fullmatch(path.name) else f"{rule}; "
    try:
        sub = validate_submission(parse_submission(path.read_bytes(), str(path)), strict_reference)
    except ValueError as err:
        raise ValueError(f"{path}: {bad_name}{'and its content: ' if bad_name else ''}{err}") from err
    if require_name and file_name(sub) != path.name:
        raise ValueError(f"{path}: {bad_name}its content names the file {file_name(sub)!r}; rename it")
    return sub
