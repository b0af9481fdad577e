"""Rendering leaderboard.md: one table per track (rows = datasets, columns = algorithms, as the
paper's table 2), IQM with a 95% stratified bootstrap CI and the budget, then the paper's published
numbers. `build_markdown` is a pure function of its inputs (sorted inputs, fixed bootstrap seed, fixed
float formats): the same submissions give a byte-identical file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .files import file_name
from .schema import TRACKS, _no_constants, _num
from .stats import BOOTSTRAP_REPS, BOOTSTRAP_SEED, iqm, stratified_bootstrap_ci


def seed_scores(sub: dict) -> np.ndarray:
    """One score per seed: the mean normalized score over that seed's episodes."""
    return np.asarray(sub["normalized_scores"], dtype=np.float64).mean(axis=1)


# A column ranks among the others only with at least this many seeds in each of its cells. One seed's
# bootstrap interval has zero width and two seeds' is little better, so a lucky single run would otherwise
# head the table (the point of Agarwal et al. 2021 on few-run estimates); such columns follow, marked.
MIN_RANKED_SEEDS = 3

TASK_ORDER = ("gridworld", "halfcheetah", "hopper", "walker2d")
QUALITY_ORDER = ("random", "medium", "mixed", "medexp")


def _row_key(dataset: str | None):
    if dataset is None:
        return (-1, -1, "")
    _, task, name = dataset.split("/")
    quality = name.rsplit("-v", 1)[0]
    return (TASK_ORDER.index(task) if task in TASK_ORDER else len(TASK_ORDER),
            QUALITY_ORDER.index(quality) if quality in QUALITY_ORDER else len(QUALITY_ORDER), dataset)


def _count(n: int) -> str:
    for div, unit in ((10**9, "G"), (10**6, "M"), (10**3, "k")):
        if n >= div:
            return f"{n / div:.3g}{unit}"
    return str(n)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _budget(subs: list[dict]) -> str:
    steps = max(s["training_budget"]["gradient_steps"] for s in subs)
    rollouts = max(s["training_budget"]["rollouts_collected"] for s in subs)
    dyn = "/".join(sorted({s["training_budget"]["dynamics"] for s in subs}))
    varies = len({(s["training_budget"]["gradient_steps"], s["training_budget"]["rollouts_collected"])
                  for s in subs}) > 1
    return f"{'<= ' if varies else ''}{_count(steps)} steps, {_count(rollouts)} rollouts, dynamics: {dyn}"


def _track_section(track: str, subs: list[dict]) -> list[str]:
    lines = [f"## {TRACKS[track][0]}", ""]
    if not subs:
        return lines + ["_No submissions yet._", ""]
    cells = {(s["dataset_id"], s["algorithm"]): s for s in subs}
    datasets = sorted({s["dataset_id"] for s in subs}, key=_row_key)
    by_algo = {a: [s for s in subs if s["algorithm"] == a] for a in {s["algorithm"] for s in subs}}
    stats = {a: iqm(np.concatenate([seed_scores(s) for s in ss])) for a, ss in by_algo.items()}
    unranked = {a for a, ss in by_algo.items() if min(len(s["seeds"]) for s in ss) < MIN_RANKED_SEEDS}
    algos = sorted(by_algo, key=lambda a: (a in unranked, -float(stats[a]), a.lower(), a))
    rows = []
    for d in datasets:
        row = ["mu0 (no dataset)" if d is None else d]
        for a in algos:
            s = cells.get((d, a))
            if s is None:
                row.append("—")
                continue
            x = seed_scores(s)
            row.append(f"{x.mean():.1f} ± {x.std():.1f} (n={len(x)})")
        rows.append(row)
    iqm_row, budget_row = ["**IQM [95% CI]**"], ["Budget (max)"]
    for a in algos:
        lo, hi = stratified_bootstrap_ci([seed_scores(s) for s in by_algo[a]])
        cover = "" if len(by_algo[a]) == len(datasets) else f", {len(by_algo[a])}/{len(datasets)} datasets"
        unrank = f", unranked: n < {MIN_RANKED_SEEDS}" if a in unranked else ""
        iqm_row.append(f"**{float(stats[a]):.1f}** [{lo:.1f}, {hi:.1f}]{cover}{unrank}")
        budget_row.append(_budget(by_algo[a]))
    lines += _table(["Dataset", *algos], [*rows, iqm_row, budget_row]) + ["", "<details><summary>Submissions"
                                                                          "</summary>", ""]
    detail = [[s["algorithm"], s["dataset_id"] or "mu0", str(len(s["seeds"])), str(s["episodes"]),
               str(s["training_budget"]["gradient_steps"]), str(s["training_budget"]["rollouts_collected"]),
               s["training_budget"]["dynamics"], s["hardware"], s["code_version"], s["eor_version"], s["date"],
               f"`{file_name(s)}`"] for s in sorted(subs, key=lambda s: (_row_key(s["dataset_id"]),
                                                                        s["algorithm"]))]
    header = ["Algorithm", "Dataset", "Seeds", "Episodes/seed", "Gradient steps", "Rollouts", "Dynamics",
              "Hardware", "Code version", "eor", "Date", "File"]
    return lines + _table(header, detail) + ["", "</details>", ""]


def load_paper_reference(path: str | os.PathLike) -> dict:
    """The paper's published table (a data file in leaderboard/), shape-checked."""
    try:
        ref = json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=_no_constants)
    except (ValueError, UnicodeDecodeError) as err:  # JSONDecodeError is a ValueError: say which file
        raise ValueError(f"{path}: not a paper-reference JSON file: {err}") from None
    if not isinstance(ref, dict) or not isinstance(ref.get("tables"), list):
        raise ValueError(f"{path}: a paper-reference file is an object with a 'tables' list")
    for key in ("source", "note"):
        if not isinstance(ref.get(key), str):
            raise ValueError(f"{path}: field {key!r} must be a string")
    for t, table in enumerate(ref["tables"]):
        if not (isinstance(table, dict) and isinstance(table.get("title"), str)
                and isinstance(table.get("columns"), list) and isinstance(table.get("rows"), list)):
            raise ValueError(f"{path}: tables[{t}] must be an object with a 'title', a 'columns' list and a "
                             "'rows' list")
        names = [("title", table["title"])] + [(f"columns[{c}]", name) for c, name in enumerate(table["columns"])]
        names += [(f"rows[{r}][0]", row[0]) for r, row in enumerate(table["rows"]) if isinstance(row, list) and row]
        for where, name in names:  # each is a markdown table cell or heading: a string on one line, no '|'
            if not isinstance(name, str) or not name.strip() or "|" in name or "\n" in name:
                raise ValueError(f"{path}: tables[{t}].{where} must be a one-line string without '|', got {name!r}")
        for r, row in enumerate(table["rows"]):
            if not (isinstance(row, list) and row and isinstance(row[0], str)):
                raise ValueError(f"{path}: tables[{t}].rows[{r}] must be a list [name, [mean, std], ...]")
            if len(row) != len(table["columns"]) + 1:
                raise ValueError(f"{path}: tables[{t}] row {row[0]!r} has {len(row) - 1} values for "
                                 f"{len(table['columns'])} columns")
            if not all(isinstance(cell, list) and len(cell) == 2 for cell in row[1:]):
                raise ValueError(f"{path}: tables[{t}] row {row[0]!r}: each value must be a pair [mean, std]")
            for mean, std in row[1:]:
                _num(mean, f"tables[{t}].{row[0]}")
                if std is not None:
                    _num(std, f"tables[{t}].{row[0]}", 0.0)
    return ref


def _paper_section(ref: dict) -> list[str]:
    lines = ["## Reference: the paper's published D4RL v2 numbers (not directly comparable)", "",
             f"From {ref['source']}. {ref['note']} These are **not** eor results: eor uses its own datasets "
             "and the Gymnasium -v5 environments, so they serve only as a guide.", ""]
    for table in ref["tables"]:
        rows = [[row[0]] + [f"{m:.1f}" if s is None else f"{m:.1f} ± {s:.1f}" for m, s in row[1:]]
                for row in table["rows"]]
        lines += [f"### {table['title']}", ""] + _table(["Dataset", *table["columns"]], rows) + [""]
    return lines


def build_markdown(subs: list[dict], paper_reference: dict, source: str | Path = "leaderboard/submissions") -> str:
    """leaderboard.md as a string: a pure, deterministic function of its inputs (`source`: the submissions'
    directory; any checkout's leaderboard/submissions is named so, wherever the checkout lies)."""
    source = Path(source)
    if source.absolute().parts[-2:] == ("leaderboard", "submissions"):
        source = Path("leaderboard/submissions")
    lines = ["# eor leaderboard", "",
             f"Generated by `eor leaderboard build` from `{source.as_posix()}/`; do not edit by hand. "
             "How to evaluate and submit: [docs/evaluation.md](docs/evaluation.md).", "",
             "Scores are normalized returns on the real evaluation env (0 = the reference minimum, 100 = the "
             "reference maximum: grid world random / optimal policy; MuJoCo the dataset's `ref_min_score` / "
             "`ref_max_score`). A cell is mean ± std (population) over seeds of each seed's mean over "
             "episodes, with the seed count n. Rows are datasets, columns algorithms, ordered by IQM: first those "
             f"with at least {MIN_RANKED_SEEDS} seeds in every cell, then, marked unranked, those with fewer. "
             f"IQM is the interquartile mean of all (dataset, seed) scores of an algorithm in a track, with a "
             f"95% stratified bootstrap confidence interval ({BOOTSTRAP_REPS} resamples, datasets as strata, "
             f"seed {BOOTSTRAP_SEED}). With fewer than 4 scores the IQM trims nothing (it is their mean), and a "
             "single seed's interval has zero width. A track's columns may "
             "differ in setting (e.g. the grid world's k = 5 and k = 10, in the names' brackets) and in budget. "
             "Budget: training gradient steps, rollouts collected and dynamics used.",
             ""]
    for track in TRACKS:
        lines += _track_section(track, [s for s in subs if s["track"] == track])
    return "\n".join(lines + _paper_section(paper_reference)).rstrip("\n") + "\n"
