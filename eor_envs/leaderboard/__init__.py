"""The eor leaderboard: submission schema and validation (:mod:`.schema`), IQM statistics
(:mod:`.stats`), rendering `leaderboard.md` (:mod:`.render`), and the commands

* `eor submit --results eval.json [...] --algorithm A --track T ...`: one validated submission file;
* `eor leaderboard build [--check]`: regenerate (or check) `leaderboard.md`;
* `eor leaderboard validate [FILE ...]`: check submission files, reference scores included.

`add_parser(subparsers, command)` is called once per command name ("submit", "leaderboard").
Default paths are relative to the working directory (the root of an eor checkout).
"""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path

from ..atomic import atomic_write_json, atomic_write_text, check_output_path
from ..evaluation import eval_env_for_dataset
from .files import file_name, load_submission_file, load_submissions, spelling_conflicts, submission_paths
from .render import build_markdown, load_paper_reference, seed_scores
from .schema import (
    MAX_FILE_BYTES,
    MAX_SEEDS,
    MAX_TOTAL_EPISODES,
    SCHEMA_VERSION,
    TRACKS,
    SubmissionError,
    parse_submission,
    trusted_reference,
    validate_submission,
)
from .stats import iqm, stratified_bootstrap_ci

SUBMISSIONS_DIR = Path("leaderboard/submissions")
PAPER_REFERENCE = Path("leaderboard/paper_reference.json")
OUTPUT = Path("leaderboard.md")
MERGED_FIELDS = ("env_id", "dataset_id", "episodes", "num_envs", "reference_scores", "eor_version")

__all__ = ["SCHEMA_VERSION", "TRACKS", "SubmissionError", "add_parser", "build", "build_markdown",
           "file_name", "iqm", "load_paper_reference", "load_submissions", "make_submission",
           "parse_submission", "seed_scores", "stratified_bootstrap_ci", "validate_submission"]


def make_submission(results: list[dict], algorithm: str, track: str, code_version: str, gradient_steps: int,
                    rollouts_collected: int, dynamics: str, hardware: str, date: str | None = None,
                    dataset_id: str | None = None) -> dict:
    """A validated submission from one or more `eor evaluate --json` results (their seeds are joined)."""
    if not results:
        raise ValueError("need at least one evaluation result")
    first = results[0]
    for i, r in enumerate(results):
        for key in MERGED_FIELDS:
            if key not in r:
                raise SubmissionError(key, f"missing from evaluation result {i}")
            if r[key] != first[key]:
                raise SubmissionError(key, f"evaluation results disagree: {first[key]!r} vs {r[key]!r}")
    for i, r in enumerate(results):  # the per-seed fields are joined below: each must be there, as a list
        for key in ("seeds", "returns"):
            if key not in r:
                raise SubmissionError(key, f"missing from evaluation result {i}")
            if not isinstance(r[key], list):
                raise SubmissionError(key, f"must be a list in evaluation result {i}, got {type(r[key]).__name__}")
        if r.get("normalized_scores") is not None and not isinstance(r["normalized_scores"], list):
            raise SubmissionError("normalized_scores", f"must be a list in evaluation result {i}, got "
                                  f"{type(r['normalized_scores']).__name__}")
        for key in ("returns", "normalized_scores"):  # joined, a short list here would shift later seeds' rows
            if isinstance(r.get(key), list) and len(r[key]) != len(r["seeds"]):
                raise SubmissionError(key, f"evaluation result {i} has {len(r[key])} rows for its "
                                      f"{len(r['seeds'])} seeds")
    if first["reference_scores"] is None or any(r.get("normalized_scores") is None for r in results):
        raise SubmissionError("normalized_scores", "the evaluation has no normalized scores; evaluate MuJoCo "
                              "policies with --dataset so that the reference scores are known")
    ref = first["reference_scores"]  # `eor evaluate --json` writes [min, max]
    if not (isinstance(ref, list) and len(ref) == 2 and all(type(x) in (int, float) for x in ref)):
        raise SubmissionError("reference_scores", f"must be a list [min, max] of two numbers, got {ref!r}")
    if dataset_id is not None and first["dataset_id"] not in (None, dataset_id):
        raise SubmissionError("dataset_id", f"the results were evaluated for {first['dataset_id']!r}, "
                              f"not {dataset_id!r}")
    if dataset_id is not None and first["dataset_id"] is None:  # blame the dataset given, not the results' env
        try:
            expected = eval_env_for_dataset(dataset_id)
        except ValueError as err:
            raise SubmissionError("dataset_id", str(err)) from err
        if expected != first["env_id"]:
            raise SubmissionError("dataset_id", f"{dataset_id!r} is evaluated on {expected!r}, but the results are "
                                  f"on {first['env_id']!r}")
    sub = {
        "schema_version": SCHEMA_VERSION, "algorithm": algorithm, "code_version": code_version, "track": track,
        "dataset_id": first["dataset_id"] if dataset_id is None else dataset_id, "eval_env_id": first["env_id"],
        "episodes": first["episodes"], "num_envs": first["num_envs"],
        "seeds": [s for r in results for s in r["seeds"]],
        "returns": [row for r in results for row in r["returns"]],
        "reference_scores": dict(zip(("min", "max"), first["reference_scores"], strict=True)),
        "normalized_scores": [row for r in results for row in r["normalized_scores"]],
        "training_budget": {"gradient_steps": gradient_steps, "rollouts_collected": rollouts_collected,
                            "dynamics": dynamics},
        "hardware": hardware, "date": date or dt.datetime.now(dt.timezone.utc).date().isoformat(),
        "eor_version": first["eor_version"],
    }
    return validate_submission(sub, strict_reference=True)


def build(submissions_dir=SUBMISSIONS_DIR, paper_reference=PAPER_REFERENCE) -> str:
    """leaderboard.md's text for the submissions in `submissions_dir`."""
    return build_markdown(load_submissions(submissions_dir), load_paper_reference(paper_reference),
                          source=submissions_dir)


# ----------------------------------------------------------------------------- CLI
def add_parser(subparsers, command: str) -> None:
    if command == "submit":
        p = subparsers.add_parser("submit", help="write one validated leaderboard submission")
        p.add_argument("--results", nargs="+", required=True, metavar="EVAL_JSON",
                       help="`eor evaluate --json` outputs (one per training seed, or one with all seeds)")
        p.add_argument("--algorithm", required=True)
        p.add_argument("--track", required=True, choices=sorted(TRACKS))
        p.add_argument("--code-version", required=True, help="e.g. the git commit of your agent's code")
        p.add_argument("--gradient-steps", type=int, required=True)
        p.add_argument("--rollouts-collected", type=int, required=True, help="0 for model-free training")
        p.add_argument("--dynamics", required=True, choices=["true", "learned", "none"])
        p.add_argument("--hardware", required=True, help='e.g. "1x A100" or "CPU 8 cores"')
        p.add_argument("--date", default=None, help="YYYY-MM-DD (default: today, UTC)")
        p.add_argument("--dataset", dest="dataset_id", default=None,
                       help="dataset id (grid world only; MuJoCo results carry their dataset)")
        p.add_argument("--submissions-dir", type=Path, default=SUBMISSIONS_DIR)
        p.add_argument("--replace", action="store_true", help="overwrite this cell's existing submission")
        p.set_defaults(func=_submit)
    elif command == "leaderboard":
        p = subparsers.add_parser("leaderboard", help="build or check leaderboard.md")
        sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
        b = sub.add_parser("build", help="regenerate leaderboard.md from the submissions",
                           description="Run from the repository's root: the default paths are relative to "
                                       "the working directory, where the leaderboard's files live.")
        b.add_argument("--submissions-dir", type=Path, default=SUBMISSIONS_DIR, help="default: %(default)s")
        b.add_argument("--paper-reference", type=Path, default=PAPER_REFERENCE,
                       help="the paper's tables shown beside the submissions; default: %(default)s")
        b.add_argument("--output", type=Path, default=OUTPUT, help="default: %(default)s")
        b.add_argument("--check", action="store_true", help="write nothing; exit 1 if the output is stale")
        b.set_defaults(func=_build)
        v = sub.add_parser("validate", help="validate submission files (reference scores included)")
        v.add_argument("files", nargs="*", type=Path, help="default: every file in --submissions-dir")
        v.add_argument("--submissions-dir", type=Path, default=SUBMISSIONS_DIR)
        v.set_defaults(func=_validate)
    else:
        raise ValueError(f"eor_envs.leaderboard has no command {command!r}")


def _refuse(message: str):
    """A command's own refusal: `eor_envs.cli.main` prints it as `eor <command> [<action>]: error: ...`, exit 2.
    Exceptions raised below (a file that does not parse, a result that breaks the schema) go there too, so that
    EOR_TRACEBACK=1 shows where they were raised."""
    raise SystemExit(message)


def _read_results(paths) -> list[dict]:
    """The `eor evaluate --json` files given to `eor submit`, each parsed as plain JSON and told apart from what
    a user may pass by mistake (a submission, an oversized evaluation)."""
    results = []
    for p in map(Path, paths):
        size = p.stat().st_size if p.is_file() else 0
        if size > MAX_FILE_BYTES:  # parse_submission would refuse it as a '<file>' over the limit
            _refuse(f"{p} is {size:,} bytes, more than a submission may be ({MAX_FILE_BYTES:,}): a submission holds "
                    f"at most {MAX_SEEDS} seeds and {MAX_TOTAL_EPISODES:,} episodes in all; evaluate fewer")
        result = parse_submission(p.read_bytes(), str(p))
        if "schema_version" in result and "algorithm" in result:
            _refuse(f"{p} is a leaderboard submission, not an `eor evaluate --json` result: give the evaluation "
                    "outputs the submission is made from")
        results.append(result)
    return results


def _submit(args) -> int:
    results = _read_results(args.results)
    sub = make_submission(results, args.algorithm, args.track, args.code_version, args.gradient_steps,
                          args.rollouts_collected, args.dynamics, args.hardware, args.date, args.dataset_id)
    if not Path(args.submissions_dir).is_dir():  # never a stray leaderboard/ wherever the command happened to run
        where = "" if Path(args.submissions_dir).is_absolute() else f" under {Path.cwd()}"
        _refuse(f"no submissions directory {args.submissions_dir}{where}: run from the root of your eor checkout "
                "(where leaderboard/submissions/ is) or pass --submissions-dir DIR (an existing directory)")
    path = Path(args.submissions_dir) / file_name(sub)
    if path.exists():
        theirs = _algorithm_of(path)
        if theirs is not None and theirs != sub["algorithm"]:  # two names, one file: --replace would drop the other
            _refuse(f"{path} holds the submission of {theirs!r}, whose name gives the same file as "
                    f"{sub['algorithm']!r}; name yours so that it differs in more than case and punctuation (or use "
                    "that spelling to replace it)")
        if not args.replace:
            _refuse(f"{path} exists (one submission per track, dataset and algorithm); pass --replace to overwrite it")
    if conflict := _spelling_conflict(path, sub):
        _refuse(f"{conflict}; use that spelling with --algorithm")
    atomic_write_json(path, sub, allow_nan=False)
    then = "eor leaderboard build" + ("" if Path(args.submissions_dir) == SUBMISSIONS_DIR
                                      else f" --submissions-dir {args.submissions_dir}")
    print(f"wrote {path}; now run `{then}`")
    return 0


def _algorithm_of(path: Path) -> str | None:
    """The algorithm an existing submission file names (None if it does not load: --replace may mend it)."""
    try:
        return parse_submission(path.read_bytes(), str(path)).get("algorithm")
    except (OSError, ValueError):
        return None


def _spelling_conflict(path: Path, sub: dict) -> str | None:
    """The message if the submissions beside `path` spell `sub`'s algorithm otherwise: the build would refuse the
    directory after this write. A file there that does not load is left for `eor leaderboard validate` to name."""
    if not path.parent.is_dir():
        return None
    pairs = []
    for other in submission_paths(path.parent):
        if other != path:
            try:
                pairs.append((other, load_submission_file(other, strict_reference=False)))
            except (OSError, ValueError):
                continue
    problems = [m for m in spelling_conflicts([*pairs, (path, sub)]) if m.startswith(f"{path}:")]
    return problems[0] if problems else None


def _build(args) -> int:
    for flag, path in (("--submissions-dir", args.submissions_dir), ("--paper-reference", args.paper_reference)):
        if not Path(path).exists():
            where = "" if Path(path).is_absolute() else f" under {Path.cwd()}"
            _refuse(f"no {path}{where}: run from the root of your eor checkout (where leaderboard/ is) or pass {flag}")
    if not args.check:
        check_output_path(args.output, "--output")  # refused before the build, not at its rename
    subs = load_submissions(args.submissions_dir)
    text = build_markdown(subs, load_paper_reference(args.paper_reference), source=args.submissions_dir)
    for sub in subs:  # the build cannot fail on a missing dataset, but it says what it could not check
        if trusted_reference(sub["eval_env_id"], sub["dataset_id"], strict=False) is None:
            print(f"warning: reference scores of {file_name(sub)} not checked here (no {sub['dataset_id']} "
                  "and no shipped reference scores); `eor leaderboard validate` where they exist", file=sys.stderr)
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.exists() else None
        if current != text:
            print(f"{args.output} is stale: run `eor leaderboard build`", file=sys.stderr)
            return 1
        print(f"{args.output} is up to date")
        return 0
    atomic_write_text(args.output, text)
    print(f"wrote {args.output}")
    return 0


def _validate(args) -> int:
    if not args.files and not Path(args.submissions_dir).is_dir():
        _refuse(f"no submissions directory {args.submissions_dir}")
    # A path that is not a file is the command's bad input (exit 2, before any file is checked); a file that is no
    # valid submission is the validator's verdict on it (FAIL, exit 1), as for every other file given.
    for path in args.files or ():
        if not Path(path).exists():
            _refuse(f"{path}: no such file")
        if Path(path).is_dir():
            _refuse(f"{path} is a directory: give submission files (or --submissions-dir DIR for a folder of them)")
    # the same rules as `build` (regular files named after their content), with reference scores checked
    files = args.files or submission_paths(Path(args.submissions_dir))
    if not files:
        print(f"no submission files in {args.submissions_dir}: nothing to validate")
    bad, valid = 0, []
    inside = Path(args.submissions_dir).resolve()
    for path in files:
        # a file in the submissions directory is an entry, named after its content or the build fails; a draft
        # elsewhere is checked for its content, and told the name it will need there
        entry = Path(path).absolute().parent.resolve() == inside
        try:
            sub = load_submission_file(Path(path), strict_reference=True, require_name=entry)
            valid.append((Path(path), sub))
            named = "" if entry or Path(path).name == file_name(sub) else (
                f" (its content is valid; in {args.submissions_dir} it must be named {file_name(sub)})")
            print(f"ok   {path}{named}")
        except (OSError, ValueError) as err:
            bad += 1
            print(f"FAIL {str(err) if str(err).startswith(str(path)) else f'{path}: {err}'}", file=sys.stderr)
    # across files, as build checks them: given files together with the directory's other submissions
    others = []
    if args.files and Path(args.submissions_dir).is_dir():
        given = {Path(p).resolve() for p in files}
        for path in submission_paths(Path(args.submissions_dir)):
            if path.resolve() not in given:
                try:
                    others.append((path, load_submission_file(path, strict_reference=False)))
                except (OSError, ValueError):
                    pass  # reported when that file is validated itself
    for problem in spelling_conflicts(others + valid):
        bad += 1
        print(f"FAIL {problem}", file=sys.stderr)
    return 1 if bad else 0
