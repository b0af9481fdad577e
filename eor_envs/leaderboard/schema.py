"""The submission schema and its hand-written validator.

A submission is data only: it is parsed with `json` (NaN/Infinity and duplicate keys refused), never
executed or unpickled, and checked field by field; every error names the field. Normalized scores
are recomputed from the raw returns and the *trusted* reference scores (grid-world constants; the
dataset's Minari metadata) and any mismatch is rejected. One file per (track, dataset, algorithm)
cell, named `<track>__<dataset>__<algorithm>.json` from its content (`files`).
"""

from __future__ import annotations

import datetime as dt
import json
import math
import re
from collections import Counter

import numpy as np

from ..data.ids import DATASET_IDS
from ..evaluation import (
    DATASET_ID,
    GRIDWORLD_ENV_ID,
    MAX_EPISODES,
    MAX_SEED,
    eval_env_for_dataset,
    normalize,
    reference_scores,
)

SCHEMA_VERSION = 1
TRACKS = {  # track -> (title, dynamics allowed)
    "gridworld": ("Grid world (eor/GridWorld-v0)", ("true", "learned", "none")),
    "mujoco-oracle": ("MuJoCo, oracle (true) dynamics", ("true",)),
    "mujoco-learned": ("MuJoCo, learned dynamics", ("learned",)),
    "model-free": ("MuJoCo, model-free", ("none",)),
}
MAX_FILE_BYTES = 8_000_000
MAX_SEEDS = 100
MAX_TOTAL_EPISODES = 100_000  # seeds x episodes: two lists of ~24-byte numbers each keep a file under 8 MB
SCORE_TOLERANCE = 1e-6  # recomputed normalized scores must agree to this (absolute) precision
TEXT = re.compile(r"[A-Za-z0-9 .,:;_+=/()@#~-]{1,200}")  # nothing that can break a markdown table
ALGORITHM = re.compile(r"[A-Za-z0-9][A-Za-z0-9 ._+=,()\[\]-]{0,63}")
VERSION = re.compile(r"([0-9]+)\.([0-9]+)\.([0-9]+)([.+-][A-Za-z0-9.+-]*)?")
TOP_FIELDS = ("schema_version", "algorithm", "code_version", "track", "dataset_id", "eval_env_id", "episodes",
              "num_envs", "seeds", "returns", "reference_scores", "normalized_scores", "training_budget",
              "hardware", "date", "eor_version")
BUDGET_FIELDS = ("gradient_steps", "rollouts_collected", "dynamics")
DATE = re.compile(r"[0-9]{4}-[0-9]{2}-[0-9]{2}")


class SubmissionError(ValueError):
    """A submission breaks the schema; the message starts with the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"field {field!r}: {problem}")
        self.field = field


# ----------------------------------------------------------------------------- parsing
def _no_constants(name):
    raise ValueError(f"{name} is not allowed in a submission (numbers must be finite)")


def _no_duplicates(pairs):
    dup = sorted(k for k, n in Counter(k for k, _ in pairs).items() if n > 1)
    if dup:
        raise ValueError(f"duplicate keys {dup}")
    return dict(pairs)


def parse_submission(data: bytes | str, source: str = "submission") -> dict:
    """Parse JSON text as plain data (no NaN/Infinity, no duplicate keys, size-limited)."""
    raw = data.encode() if isinstance(data, str) else data
    if len(raw) > MAX_FILE_BYTES:
        raise SubmissionError("<file>", f"{source} is {len(raw)} bytes; the limit is {MAX_FILE_BYTES}")
    try:
        obj = json.loads(raw.decode("utf-8"), parse_constant=_no_constants, object_pairs_hook=_no_duplicates)
    except (UnicodeDecodeError, ValueError) as err:
        raise SubmissionError("<file>", f"{source} is not valid JSON data: {err}") from err
    except RecursionError:
        raise SubmissionError("<file>", f"{source} is nested too deeply to be a submission") from None
    if not isinstance(obj, dict):
        raise SubmissionError("<file>", f"{source} must hold a JSON object, got {type(obj).__name__}")
    return obj


# ----------------------------------------------------------------------------- validation
def _int(obj, field, lo, hi):
    if isinstance(obj, bool) or not isinstance(obj, int):
        raise SubmissionError(field, f"must be an integer, got {type(obj).__name__} {obj!r}")
    if not lo <= obj <= hi:
        raise SubmissionError(field, f"must be in [{lo}, {hi}], got {obj}")
    return obj


def _num(obj, field, lo=-math.inf, hi=math.inf):
    if isinstance(obj, bool) or not isinstance(obj, (int, float)):
        raise SubmissionError(field, f"must be a number, got {type(obj).__name__} {obj!r}")
    try:
        finite = math.isfinite(obj)
    except OverflowError:  # an integer too large for a float
        finite = False
    if not finite:
        raise SubmissionError(field, f"must be finite, got {str(obj)[:40]}")
    if not lo <= obj <= hi:
        raise SubmissionError(field, f"must be in [{lo}, {hi}], got {obj}")
    return float(obj)


def _str(obj, field, pattern, what):
    if not isinstance(obj, str):
        raise SubmissionError(field, f"must be a string ({what}), got {type(obj).__name__}")
    if not pattern.fullmatch(obj):
        raise SubmissionError(field, f"must be {what}, got {obj!r}")
    return obj


def _list(obj, field, length=None, lo=1, hi=MAX_EPISODES):
    if not isinstance(obj, list):
        raise SubmissionError(field, f"must be a list, got {type(obj).__name__}")
    if length is not None and len(obj) != length:
        raise SubmissionError(field, f"must have {length} entries, got {len(obj)}")
    if not lo <= len(obj) <= hi:
        raise SubmissionError(field, f"must have between {lo} and {hi} entries, got {len(obj)}")
    return obj


def _keys(obj, field, expected):
    if not isinstance(obj, dict):
        raise SubmissionError(field, f"must be an object, got {type(obj).__name__}")
    unknown = sorted(set(obj) - set(expected))
    if unknown:
        raise SubmissionError(f"{field}.{unknown[0]}" if field else unknown[0], "unknown field")
    for key in expected:
        if key not in obj:
            raise SubmissionError(f"{field}.{key}" if field else key, "missing")


def return_bounds(env_id: str) -> tuple[float, float]:
    """Range any episode return on `env_id` can take (grid world: rewards in (0, 1], H = 30 steps)."""
    if env_id == GRIDWORLD_ENV_ID:
        from ..gridworld.core import DEFAULT_PARAMS
        return 0.0, float(DEFAULT_PARAMS.horizon)
    return -1e6, 1e6


def trusted_reference(env_id: str, dataset_id: str | None, strict: bool) -> tuple[float, float] | None:
    """The reference scores a submission is checked against: the grid-world constants; else the dataset's
    Minari metadata when it is on this machine, else the shipped per-task reference scores
    (`eor_envs.data.reference`, which every build of that task's datasets stores). None if neither is
    available and not `strict`."""
    try:
        return reference_scores(env_id, dataset_id)  # the evaluator's own: constants, metadata, the shipped scores
    except ValueError as err:
        if strict:
            raise SubmissionError("reference_scores", f"cannot be checked on this machine: {err}") from err
        return None


def _algorithm(obj: dict) -> None:
    _str(obj["algorithm"], "algorithm", ALGORITHM, "1-64 letters, digits, spaces or ._+=,()[]-")
    if "](" in obj["algorithm"]:  # a markdown link
        raise SubmissionError("algorithm", f"must not contain '](', got {obj['algorithm']!r}")
    if obj["algorithm"] != " ".join(obj["algorithm"].split()):  # one spelling per name in the table
        raise SubmissionError("algorithm", f"must not end in or repeat spaces, got {obj['algorithm']!r}")


def _date(obj: dict, today: dt.date | None) -> None:
    date = obj["date"]
    try:
        day = dt.date.fromisoformat(date) if isinstance(date, str) and DATE.fullmatch(date) else None
    except ValueError:
        day = None
    if day is None:
        raise SubmissionError("date", f"must be a date YYYY-MM-DD, got {date!r}")
    today = today or dt.datetime.now(dt.timezone.utc).date()
    if not dt.date(2020, 1, 1) <= day <= today + dt.timedelta(days=1):
        raise SubmissionError("date", f"must lie between 2020-01-01 and today (UTC, +1 day for time zones), "
                                      f"got {date}")


def _release(version: str) -> tuple[int, int, int]:
    major, minor, patch = VERSION.match(version).group(1, 2, 3)
    return int(major), int(minor), int(patch)


def _eor_version(obj: dict) -> None:
    """A version like 0.1.0, and not a later release than the eor checking it: results from a newer eor may
    come from environments or scoring this one does not know, so they are checked by that eor or a later one."""
    from .. import __version__  # here, not at the top: eor_envs imports this package while it loads

    version = _str(obj["eor_version"], "eor_version", VERSION, "a version like 0.1.0")
    if _release(version) > _release(__version__):
        raise SubmissionError("eor_version", f"{version} is newer than this eor ({__version__}); check the "
                                             f"submission with eor {version} or later")


def _where(obj: dict) -> tuple[str, str | None, str]:
    """(track, dataset_id, eval_env_id), consistent with one another."""
    track = obj["track"]
    if not isinstance(track, str) or track not in TRACKS:
        raise SubmissionError("track", f"must be one of {sorted(TRACKS)}, got {track!r}")
    dataset = obj["dataset_id"]
    if dataset is None:
        if track != "gridworld" and obj["eval_env_id"] == GRIDWORLD_ENV_ID:
            raise SubmissionError("track", f"results on {GRIDWORLD_ENV_ID} belong to the 'gridworld' track, "
                                           f"not {track!r}")
        if track != "gridworld":
            raise SubmissionError("dataset_id", "may be null (rollouts from mu0) only on the gridworld track")
    else:
        _str(dataset, "dataset_id", DATASET_ID, "an eor dataset id like eor/hopper/medium-v0")
        if dataset not in DATASET_IDS:
            raise SubmissionError("dataset_id", f"is not an eor dataset: {dataset!r} (`eor datasets list`)")
    env_id = obj["eval_env_id"]
    try:
        expected_env = GRIDWORLD_ENV_ID if dataset is None else eval_env_for_dataset(dataset)
    except ValueError as err:
        raise SubmissionError("dataset_id", str(err)) from err
    if env_id != expected_env:
        raise SubmissionError("eval_env_id", f"must be {expected_env!r} for dataset {dataset!r}, got {env_id!r}")
    if (track == "gridworld") != (env_id == GRIDWORLD_ENV_ID):
        raise SubmissionError("track", f"track {track!r} does not hold results on {env_id!r}")
    return track, dataset, env_id


def _total_episodes(n_seeds: int, episodes: int) -> None:
    if n_seeds * episodes > MAX_TOTAL_EPISODES:
        raise SubmissionError("episodes", f"{n_seeds} seeds x {episodes} episodes = {n_seeds * episodes:,} "
                                          f"episodes; a submission holds at most {MAX_TOTAL_EPISODES:,} in all")


def _seeds(obj: dict) -> list:
    seeds = _list(obj["seeds"], "seeds", hi=MAX_SEEDS)
    for i, s in enumerate(seeds):
        _int(s, f"seeds[{i}]", 0, MAX_SEED)
    if len(set(seeds)) != len(seeds):
        raise SubmissionError("seeds", f"must be distinct, got {seeds}")
    return seeds


def _returns(obj: dict, env_id: str, n_seeds: int, episodes: int) -> list:
    lo, hi = return_bounds(env_id)
    returns = _list(obj["returns"], "returns", n_seeds)
    for i, row in enumerate(returns):
        for j, r in enumerate(_list(row, f"returns[{i}]", episodes)):
            _num(r, f"returns[{i}][{j}]", lo, hi)
    return returns


def _reference(obj: dict, env_id: str, dataset: str | None, strict: bool) -> tuple[float, float]:
    _keys(obj["reference_scores"], "reference_scores", ("min", "max"))
    ref = (_num(obj["reference_scores"]["min"], "reference_scores.min"),
           _num(obj["reference_scores"]["max"], "reference_scores.max"))
    if not ref[1] > ref[0]:
        raise SubmissionError("reference_scores", f"max must exceed min, got {ref}")
    trusted = trusted_reference(env_id, dataset, strict)
    if trusted is not None and not np.allclose(ref, trusted, rtol=0, atol=SCORE_TOLERANCE):
        raise SubmissionError("reference_scores", f"must be the reference scores of {dataset or env_id}, "
                              f"{list(trusted)}, got {list(ref)}")
    return ref


def _normalized(obj: dict, n_seeds: int, episodes: int, returns: list | None, ref: tuple | None) -> None:
    norm = _list(obj["normalized_scores"], "normalized_scores", n_seeds)
    for i, row in enumerate(norm):
        for j, x in enumerate(_list(row, f"normalized_scores[{i}]", episodes)):
            _num(x, f"normalized_scores[{i}][{j}]")
    if returns is None or ref is None:  # (their own problems are reported) nothing to recompute from
        return
    recomputed = normalize(returns, ref)
    bad = np.argwhere(~np.isclose(np.asarray(norm, dtype=float), recomputed, rtol=0, atol=SCORE_TOLERANCE))
    if len(bad):
        i, j = bad[0]
        raise SubmissionError(f"normalized_scores[{i}][{j}]", f"is {norm[i][j]} but the return {returns[i][j]} "
                              f"normalizes to {recomputed[i, j]}")


def _budget(obj: dict, track: str) -> None:
    budget = obj["training_budget"]
    _keys(budget, "training_budget", BUDGET_FIELDS)
    _int(budget["gradient_steps"], "training_budget.gradient_steps", 0, 10**12)
    rollouts = _int(budget["rollouts_collected"], "training_budget.rollouts_collected", 0, 10**15)
    if budget["dynamics"] not in TRACKS[track][1]:
        raise SubmissionError("training_budget.dynamics", f"must be one of {list(TRACKS[track][1])} on track "
                              f"{track!r}, got {budget['dynamics']!r}")
    if budget["dynamics"] == "none" and rollouts != 0:
        raise SubmissionError("training_budget.rollouts_collected", f"must be 0 without dynamics, got {rollouts}")


def submission_problems(obj: dict, strict_reference: bool = True, today: dt.date | None = None
                        ) -> list[SubmissionError]:
    """Every problem of `obj`: unknown and missing fields, then each part of the schema in its order. A part that
    needs another (the returns need the seeds and the env's bounds) is checked only once that one passed, so one
    mistake gives one problem; within a part, the first problem."""
    if not isinstance(obj, dict):
        return [SubmissionError("<file>", f"must hold a JSON object, got {type(obj).__name__}")]
    problems: list[SubmissionError] = []
    problems += [SubmissionError(k, "unknown field") for k in sorted(set(obj) - set(TOP_FIELDS))]
    problems += [SubmissionError(k, "missing") for k in TOP_FIELDS if k not in obj]

    def attempt(check, *args, needs=(), after=()):
        """check(obj, *args), its SubmissionError recorded. Skipped when a field in `needs` is missing or a value in
        `after` (what an earlier check returned) is None: that problem is already reported."""
        if any(k not in obj for k in needs) or any(a is None for a in after):
            return None
        try:
            return check(obj, *args)
        except SubmissionError as err:
            problems.append(err)
            return None

    def version(o):
        if _int(o["schema_version"], "schema_version", 0, 10**6) != SCHEMA_VERSION:
            raise SubmissionError("schema_version", f"must be {SCHEMA_VERSION}, got {o['schema_version']}")

    attempt(version, needs=("schema_version",))
    attempt(_algorithm, needs=("algorithm",))
    for key, pattern, what in (("code_version", TEXT, "1-200 characters of [A-Za-z0-9 .,:;_+=/()@#~-]"),
                               ("hardware", TEXT, "1-200 characters of [A-Za-z0-9 .,:;_+=/()@#~-]")):
        attempt(lambda o, k=key, p=pattern, w=what: _str(o[k], k, p, w), needs=(key,))
    attempt(_eor_version, needs=("eor_version",))
    track, dataset, env_id = attempt(_where, needs=("track", "dataset_id", "eval_env_id")) or (None, None, None)
    episodes = attempt(lambda o: _int(o["episodes"], "episodes", 1, MAX_EPISODES), needs=("episodes",))
    attempt(lambda o: _int(o["num_envs"], "num_envs", 1, episodes), needs=("num_envs",), after=(episodes,))
    seeds = attempt(_seeds, needs=("seeds",))
    n_seeds = None if seeds is None else len(seeds)
    attempt(lambda o: _total_episodes(n_seeds, episodes), needs=(), after=(n_seeds, episodes))
    returns = attempt(_returns, env_id, n_seeds, episodes, needs=("returns",), after=(env_id, n_seeds, episodes))
    ref = attempt(_reference, env_id, dataset, strict_reference, needs=("reference_scores",), after=(env_id,))
    attempt(_normalized, n_seeds, episodes, returns, ref, needs=("normalized_scores",), after=(n_seeds, episodes))
    attempt(_budget, track, needs=("training_budget",), after=(track,))
    attempt(_date, today, needs=("date",))
    return problems


def validate_submission(obj: dict, strict_reference: bool = True, today: dt.date | None = None) -> dict:
    """Check `obj` against the schema; return it unchanged or raise SubmissionError naming the field.

    Every problem is found (`submission_problems`): the error's `field` is the first's, its message lists them
    all, one per line, and `errors` holds them. `strict_reference=False` accepts MuJoCo reference scores that cannot
    be checked here because the dataset is not on this machine (the build); `eor submit` always checks them.
    """
    problems = submission_problems(obj, strict_reference, today)
    if problems:
        first = problems[0]
        more = "".join(f"\n  {p}" for p in problems[1:])
        err = SubmissionError(first.field, str(first).removeprefix(f"field {first.field!r}: ")
                              + (f"\n  and {len(problems) - 1} more:{more}" if more else ""))
        err.errors = problems
        raise err
    return obj
