"""Run logging: a CSV of per-epoch metrics (resumable) and a tqdm progress bar that can be off.

TensorBoard is not used: the CSV is the record, and plots are made from it."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from tqdm.auto import tqdm

from eor_envs.atomic import atomic_path


class CSVLogger:
    """Appends one row per `log(row)`; columns are those of the first row, plus any key a later row adds
    (the file is then rewritten with the new column, empty in the earlier rows).

    `resume_from(step)` keeps only rows with `step_key` <= step (rows written after the last
    checkpoint are dropped, so a resumed run does not duplicate them). The file is rewritten
    atomically on resume and appended (and flushed) per row otherwise.
    """

    def __init__(self, path: str | os.PathLike, step_key: str = "epoch"):
        self.path = Path(path)
        self.step_key = step_key
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fields: list[str] | None = None

    def rows(self) -> list[dict[str, str]]:
        if not self.path.is_file():
            return []
        with open(self.path, newline="") as f:
            return list(csv.DictReader(f))

    def resume_from(self, step: int) -> None:
        rows = [r for r in self.rows() if int(float(r[self.step_key])) <= step]
        self.fields = list(rows[0].keys()) if rows else None
        with atomic_path(self.path) as tmp, open(tmp, "w", newline="") as f:
            if rows:
                w = csv.DictWriter(f, fieldnames=self.fields)
                w.writeheader()
                w.writerows(rows)

    def _add_columns(self, keys: list[str]) -> None:
        rows = self.rows()
        self.fields = [*self.fields, *keys]
        with atomic_path(self.path) as tmp, open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields)
            w.writeheader()
            w.writerows(rows)

    def start_fresh(self) -> None:
        if self.path.exists():
            self.path.unlink()
        self.fields = None

    def log(self, row: dict) -> None:
        new = self.fields is None
        if new:
            self.fields = list(row.keys())
        extra = [k for k in row if k not in self.fields]
        if extra:  # a metric added since the file was started (e.g. a run resumed with newer code):
            self._add_columns(extra)  # rewrite it with the new columns, empty in the earlier rows
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields)
            if new:
                w.writeheader()
            w.writerow(row)


def progress(iterable=None, total: int | None = None, desc: str = "", enabled: bool | None = True, **kw):
    """A tqdm bar: off when `enabled` is False; with None, only where stderr is a terminal (tqdm's disable=None)."""
    return tqdm(iterable, total=total, desc=desc, disable=None if enabled is None else not enabled,
                dynamic_ncols=True, leave=False, **kw)
