"""Trust: every kind of bad submission is rejected, with the offending field named."""

from __future__ import annotations

import copy
import datetime as dt
import json
import os

import numpy as np
import pytest

from eor_envs.leaderboard import (
    SubmissionError,
    file_name,
    load_submissions,
    make_submission,
    parse_submission,
    validate_submission,
)
from eor_envs.leaderboard.files import load_submission_file


def _set(sub, path, value):
    *parents, last = path
    target = sub
    for p in parents:
        target = target[p]
    if value is _DELETE:
        del target[last]
    else:
        target[last] = value


_DELETE = object()

# (what is broken, path into the submission, bad value, the field the error must name, words in the message)
BAD = [
    ("unknown top-level field", ("extra",), 1, "extra", "unknown field"),
    ("unknown budget field", ("training_budget", "gpus"), 8, "training_budget.gpus", "unknown field"),
    ("missing field", ("hardware",), _DELETE, "hardware", "missing"),
    ("string for an integer", ("episodes",), "4", "episodes", "must be an integer"),
    ("bool for an integer", ("training_budget", "gradient_steps"), True, "training_budget.gradient_steps",
     "must be an integer"),
    ("float for an integer", ("num_envs",), 4.0, "num_envs", "must be an integer"),
    ("negative seed", ("seeds", 0), -1, "seeds[0]", "must be in"),
    ("duplicate seeds", ("seeds",), [0, 0, 1], "seeds", "distinct"),
    ("return above the grid world's maximum", ("returns", 1, 2), 31.0, "returns[1][2]", "must be in"),
    ("return of the wrong type", ("returns", 0, 0), "12", "returns[0][0]", "must be a number"),
    ("wrong number of episodes", ("returns", 0), [1.0, 2.0], "returns[0]", "must have 4 entries"),
    ("wrong number of seeds", ("normalized_scores",), [[0.0] * 4], "normalized_scores", "must have 3 entries"),
    ("normalized score not matching its return", ("normalized_scores", 2, 1), 99.0, "normalized_scores[2][1]",
     "normalizes to"),
    ("forged reference scores", ("reference_scores", "min"), 5.0, "reference_scores", "must be the reference"),
    ("reference max below min", ("reference_scores", "max"), -1.0, "reference_scores", "max must exceed"),
    ("unknown track", ("track",), "atari", "track", "must be one of"),
    ("grid-world results on a MuJoCo track", ("track",), "model-free", "track", "does not hold results"),
    ("wrong evaluation env", ("eval_env_id",), "Hopper-v5", "eval_env_id", "must be 'eor/GridWorld-v0'"),
    ("dataset id that is not an eor id", ("dataset_id",), "hopper-medium-v2", "dataset_id", "eor dataset id"),
    ("markdown-breaking algorithm name", ("algorithm",), "RAVL | <b>x</b>", "algorithm", "letters, digits"),
    ("markdown link in the algorithm name", ("algorithm",), "RAVL](x", "algorithm", "must not contain"),
    ("newline in hardware", ("hardware",), "CPU\nGPU", "hardware", "characters of"),
    ("empty code version", ("code_version",), "", "code_version", "characters of"),
    ("bad date", ("date",), "2026-13-01", "date", "YYYY-MM-DD"),
    ("date in the future", ("date",), "2999-01-01", "date", "between 2020-01-01 and today"),
    ("wrong schema version", ("schema_version",), 2, "schema_version", "must be 1"),
    ("bad eor version", ("eor_version",), "latest", "eor_version", "a version like"),
    ("an eor release newer than this one", ("eor_version",), "0.99.0", "eor_version", "is newer than this eor"),
    ("num_envs above episodes", ("num_envs",), 5, "num_envs", "must be in [1, 4]"),
    ("budget not an object", ("training_budget",), [1, 2], "training_budget", "must be an object"),
    ("too many gradient steps", ("training_budget", "gradient_steps"), 10**13, "training_budget.gradient_steps",
     "must be in"),
    ("track of the wrong type", ("track",), ["gridworld"], "track", "must be one of"),
    ("a return too large for a float", ("returns", 0, 0), 10**400, "returns[0][0]", "must be finite"),
    ("an id of the right form that names no eor dataset", ("dataset_id",), "eor/gridworld/bogus-v9", "dataset_id",
     "is not an eor dataset"),
    ("an ISO week date", ("date",), "2024-W01-1", "date", "YYYY-MM-DD"),
    ("a date padded to 10 characters", ("date",), "20240101  ", "date", "YYYY-MM-DD"),
    ("a trailing space in the algorithm", ("algorithm",), "RAVL ", "algorithm", "spaces"),
    ("more episodes in all than a submission holds", ("episodes",), 40_000, "episodes",
     "3 seeds x 40000 episodes = 120,000 episodes; a submission holds at most 100,000 in all"),
]


@pytest.mark.parametrize("what, path, value, field, words", BAD, ids=[b[0] for b in BAD])
def test_bad_submission_is_rejected_naming_the_field(submission, what, path, value, field, words):
    validate_submission(copy.deepcopy(submission))  # the fixture itself is valid
    _set(submission, path, value)
    with pytest.raises(SubmissionError) as info:
        validate_submission(submission)
    assert info.value.field == field, str(info.value)
    assert f"field {field!r}" in str(info.value) and words in str(info.value), str(info.value)


def test_every_problem_of_a_submission_is_reported_at_once(submission):
    """A draft is fixed in one round: independent problems are all listed; a field that depends on a broken one
    (the returns on the seeds) is not checked against it, so one mistake gives one problem."""
    del submission["hardware"]
    submission["date"] = "2026-13-01"
    submission["returns"][1][2] = 31.0
    submission["seeds"] = [0, 0, 1]  # broken seeds: the returns' length is not checked against them
    submission["extra"] = 1
    with pytest.raises(SubmissionError) as info:
        validate_submission(submission)
    fields = [e.field for e in info.value.errors]
    assert fields == ["extra", "hardware", "seeds", "date"], str(info.value)
    assert info.value.field == "extra" and str(info.value).startswith("field 'extra': unknown field\n  and 3 more:")
    assert "field 'date': must be a date YYYY-MM-DD" in str(info.value)
    submission["seeds"] = [0, 1, 2]  # now the returns are checked, and their problem reported beside the others
    with pytest.raises(SubmissionError) as info:
        validate_submission(submission)
    assert [e.field for e in info.value.errors] == ["extra", "hardware", "returns[1][2]", "date"]


@pytest.mark.parametrize("text, words", [
    ('{"a": NaN}', "NaN is not allowed"),
    ('{"a": Infinity}', "Infinity is not allowed"),
    ('{"a": -Infinity}', "-Infinity is not allowed"),
    ('{"a": 1, "a": 2}', "duplicate keys"),
    ("[1, 2]", "must hold a JSON object"),
    ("{not json", "not valid JSON"),
    (b"\xff\xfe", "not valid JSON"),
])
def test_parsing_is_data_only(text, words):
    with pytest.raises(SubmissionError, match=words):
        parse_submission(text)


def test_deep_nesting_and_many_keys_are_refused_quickly():
    with pytest.raises(SubmissionError, match="nested too deeply"):
        parse_submission("[" * 200_000 + "]" * 200_000)
    many = "{" + ",".join(f'"k{i}": {i}' for i in range(200_000)) + ', "k7": 0}'
    with pytest.raises(SubmissionError, match=r"duplicate keys \['k7'\]"):
        parse_submission(many)  # (a per-key count was quadratic: ~hours at the size limit)


def test_oversized_file_is_rejected():
    with pytest.raises(SubmissionError, match="the limit is"):
        parse_submission(b" " * 9_000_000)


def test_nan_inside_a_submission_is_rejected(submission):
    text = json.dumps(submission).replace(str(submission["returns"][0][0]), "NaN", 1)
    with pytest.raises(SubmissionError, match="NaN"):
        validate_submission(parse_submission(text))


def test_mujoco_submission_reference_scores_checked_against_the_dataset(hopper_dataset):
    from eor_envs.evaluation import evaluate
    r = evaluate(lambda o: np.zeros((len(o), 3)), dataset_id=hopper_dataset, episodes=1, seeds=[0]).to_dict()
    sub = make_submission([r], "MOPO", "mujoco-learned", "v1", 10, 10, "learned", "CPU", date="2026-01-01")
    assert sub["reference_scores"] == {"min": -20.0, "max": 3000.0}
    with pytest.raises(SubmissionError, match="training_budget.dynamics"):
        make_submission([r], "MOPO", "mujoco-oracle", "v1", 10, 10, "learned", "CPU", date="2026-01-01")
    with pytest.raises(SubmissionError, match="training_budget.rollouts_collected"):
        make_submission([r], "BC", "model-free", "v1", 10, 10, "none", "CPU", date="2026-01-01")
    forged = copy.deepcopy(sub)
    forged["reference_scores"]["max"] = 100.0
    forged["normalized_scores"] = (100 * (np.array(r["returns"]) + 20.0) / 120.0).tolist()
    with pytest.raises(SubmissionError, match="must be the reference scores"):
        validate_submission(forged)


def test_results_to_merge_must_agree(make_submission_dict):
    from eor_envs.evaluation import evaluate
    from eor_envs.gridworld import optimal_policy
    a = evaluate(optimal_policy, "eor/GridWorld-v0", episodes=3, seeds=[0]).to_dict()
    b = evaluate(optimal_policy, "eor/GridWorld-v0", episodes=4, seeds=[1]).to_dict()
    with pytest.raises(SubmissionError, match="episodes"):
        make_submission([a, b], "X", "gridworld", "v", 0, 0, "true", "CPU")
    with pytest.raises(SubmissionError, match="seeds"):
        make_submission([a, a], "X", "gridworld", "v", 0, 0, "true", "CPU")
    c = evaluate(optimal_policy, "eor/GridWorld-v0", episodes=3, seeds=[1]).to_dict()
    merged = make_submission([a, c], "X", "gridworld", "v", 0, 0, "true", "CPU")
    assert merged["seeds"] == [0, 1] and merged["dataset_id"] is None
    for key, value, words in (("returns", None, "field 'returns': missing from evaluation result 1"),
                              ("returns", "abc", "field 'returns': must be a list in evaluation result 1, got str"),
                              ("seeds", 3, "field 'seeds': must be a list")):
        bad = {k: v for k, v in c.items() if k != key} if value is None else {**c, key: value}
        with pytest.raises(SubmissionError, match=words):
            make_submission([a, bad], "X", "gridworld", "v", 0, 0, "true", "CPU")
    # each result's rows must match its own seeds: joined totals that agree would file rows under the wrong seeds
    short = {**a, "seeds": [0, 2], "returns": a["returns"], "normalized_scores": a["normalized_scores"]}
    long = {**c, "returns": c["returns"] * 2, "normalized_scores": c["normalized_scores"] * 2}
    with pytest.raises(SubmissionError, match="field 'returns': evaluation result 0 has 1 rows for its 2 seeds"):
        make_submission([short, long], "X", "gridworld", "v", 0, 0, "true", "CPU")
    with pytest.raises(SubmissionError, match="field 'normalized_scores': evaluation result 1 has 2 rows for its 1"):
        make_submission([a, {**c, "normalized_scores": long["normalized_scores"]}], "X", "gridworld", "v", 0, 0,
                        "true", "CPU")
    for ref in (5, True, [0.0, 1.0, 2.0], {"min": 0.0, "max": 1.0}, ["0", 1.0]):  # each names the field and form
        with pytest.raises(SubmissionError, match=r"field 'reference_scores': must be a list \[min, max\]"):
            make_submission([{**a, "reference_scores": ref}], "X", "gridworld", "v", 0, 0, "true", "CPU")
    assert merged["date"] == dt.datetime.now(dt.timezone.utc).date().isoformat()


# ----------------------------------------------------------------------------- the submissions folder
def _write(directory, name, sub):
    (directory / name).write_text(json.dumps(sub))


def test_file_names_are_sanitized_and_must_match_the_content(tmp_path, make_submission_dict):
    sub = make_submission_dict(algorithm="RAVL (N=10, eta=1) [k=5]")
    assert file_name(sub) == "gridworld__gridworld-random-v0__ravl-n-10-eta-1-k-5.json"
    _write(tmp_path, file_name(sub), sub)
    assert load_submissions(tmp_path) == [sub]
    _write(tmp_path, "gridworld__gridworld-random-v0__other.json", sub)
    with pytest.raises(ValueError, match="content names the file"):
        load_submissions(tmp_path)


@pytest.mark.parametrize("name", ["../escape.json", "Upper__a__b.json", "a b.json", "x.json.bak", "a__b.json"])
def test_badly_named_files_are_rejected(tmp_path, submission, name):
    d = tmp_path / "subs"
    d.mkdir()
    target = d / name
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(submission))
    if target.parent != d:  # a name that escapes the folder is never even listed; a file inside must fail
        (d / "gridworld__x__..json").write_text("{}")
    with pytest.raises(ValueError, match="file name must match"):
        load_submissions(d)


def test_a_misnamed_draft_gets_its_content_checked_too(tmp_path, submission):
    draft = tmp_path / "nan_return.json"
    submission["seeds"] = [0, 1, 1]
    draft.write_text(json.dumps(submission))
    with pytest.raises(ValueError, match=r"nan_return\.json: file name must match .*; and its content: field 'seeds'"):
        load_submission_file(draft, strict_reference=False)
    submission["seeds"] = [0, 1, 2]
    draft.write_text(json.dumps(submission))  # valid content: the name it should have is named
    want = f"file name must match .*; its content names the file '{file_name(submission)}'"
    with pytest.raises(ValueError, match=want):
        load_submission_file(draft, strict_reference=False)


def test_links_and_folders_are_rejected(tmp_path, submission):
    real = tmp_path / "elsewhere.json"
    real.write_text(json.dumps(submission))
    d = tmp_path / "subs"
    d.mkdir()
    os.symlink(real, d / file_name(submission))
    with pytest.raises(ValueError, match="regular files"):
        load_submissions(d)


def test_one_algorithm_is_spelled_one_way_across_the_board(tmp_path, make_submission_dict):
    a = make_submission_dict(algorithm="RAVL")
    b = make_submission_dict(algorithm="ravl", dataset_id="eor/gridworld/noisy-optimal-v0")
    for sub in (a, b):
        _write(tmp_path, file_name(sub), sub)
    with pytest.raises(ValueError, match="algorithm 'RAVL' is spelled 'ravl' in another submission"):
        load_submissions(tmp_path)


def test_validate_applies_builds_rules_to_every_file(tmp_path, submission, capsys):
    from eor_envs.cli import main

    real = tmp_path / "elsewhere.json"
    real.write_text(json.dumps(submission))
    d = tmp_path / "subs"
    d.mkdir()
    os.symlink(real, d / file_name(submission))
    (d / "notes.txt").write_text("x")
    assert main(["leaderboard", "validate", "--submissions-dir", str(d)]) == 1
    err = capsys.readouterr().err
    assert "regular files" in err and "notes.txt: file name must match" in err


def test_a_bad_file_in_the_folder_is_reported_with_its_path(tmp_path, submission):
    submission["seeds"] = [0, 1, 1]
    _write(tmp_path, file_name(submission), submission)
    with pytest.raises(ValueError, match=r"gridworld__gridworld-random-v0__ravl\.json: field 'seeds'"):
        load_submissions(tmp_path)


def test_mujoco_reference_scores_that_cannot_be_checked_are_refused_by_submit(hopper_dataset, tmp_path,
                                                                             monkeypatch):
    """Without the dataset, `eor submit` cannot trust the reference scores: it refuses (or, where the
    task's reference scores are shipped, rejects this test dataset's made-up ones)."""
    from eor_envs.evaluation import evaluate
    r = evaluate(lambda o: np.zeros((len(o), 3)), dataset_id=hopper_dataset, episodes=1, seeds=[0]).to_dict()
    sub = make_submission([r], "MOPO", "mujoco-learned", "v1", 10, 10, "learned", "CPU", date="2026-01-01")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "empty"))
    with pytest.raises(SubmissionError) as info:
        validate_submission(sub)
    assert info.value.field == "reference_scores"


def test_validate_catches_one_algorithm_spelled_two_ways_as_build_does(tmp_path, make_submission_dict, capsys):
    from eor_envs.cli import main

    a = make_submission_dict(algorithm="RAVL")
    b = make_submission_dict(algorithm="ravl", dataset_id="eor/gridworld/noisy-optimal-v0")
    _write(tmp_path, file_name(a), a)
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path)]) == 0
    new = tmp_path / "new"
    new.mkdir()
    _write(new, file_name(b), b)  # a new submission checked against the board's existing ones
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path), str(new / file_name(b))]) == 1
    assert "is spelled 'RAVL' in another submission" in capsys.readouterr().err
    _write(tmp_path, file_name(b), b)
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path)]) == 1


def test_validate_refuses_a_path_that_is_no_file_as_bad_input(tmp_path, submission, capsys):
    """exit 2 and the command's error line, before any file is checked; FAIL (exit 1) is the verdict on files."""
    from eor_envs.cli import main

    good = tmp_path / file_name(submission)
    good.write_text(json.dumps(submission))
    for path, message in ((tmp_path / "none.json", "none.json: no such file"), (tmp_path, "is a directory")):
        assert main(["leaderboard", "validate", str(good), str(path)]) == 2
        out = capsys.readouterr()
        assert "eor leaderboard validate: error: " in out.err and message in out.err and "ok" not in out.out
