"""leaderboard.md: deterministic, renders with zero submissions, is never stale, and the CLI round trip
evaluate -> submit -> build works as a third party would run it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from eor_envs.cli import main
from eor_envs.leaderboard import build, build_markdown, file_name, load_paper_reference, seed_scores

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "leaderboard" / "paper_reference.json"


def test_leaderboard_md_is_up_to_date():
    """Fails when leaderboard.md was not regenerated after a change to the submissions."""
    expected = build(ROOT / "leaderboard" / "submissions", PAPER)
    current = (ROOT / "leaderboard.md").read_text(encoding="utf-8")
    assert current == expected, "leaderboard.md is stale: run `eor leaderboard build` at the project root"


def test_zero_submissions_render_every_track_and_the_paper_reference():
    text = build_markdown([], load_paper_reference(PAPER))
    for title in ("## Grid world", "## MuJoCo, oracle", "## MuJoCo, learned", "## MuJoCo, model-free"):
        assert title in text
    assert text.count("_No submissions yet._") == 4
    assert "not directly comparable" in text and "| hopper-medium | 54.1 |" in text
    assert "78.7 ± 2.0" in text and "9.5 ± 1.1" in text  # RAVL (table 2) and Oracle (table 1)


def test_build_is_deterministic_and_order_independent(make_submission_dict):
    subs = [make_submission_dict(algorithm=a) for a in ("RAVL", "SAC", "MBPO")]
    subs.append(make_submission_dict(algorithm="RAVL", dataset_id="eor/gridworld/noisy-optimal-v0"))
    ref = load_paper_reference(PAPER)
    one = build_markdown(subs, ref)
    assert one == build_markdown(list(reversed(subs)), ref) == build_markdown(subs, ref)
    assert "SAC" in one and "eor/gridworld/noisy-optimal-v0" in one and "1/2 datasets" in one


@pytest.mark.parametrize("edit, words", [
    (lambda r: r.update(tables=[1]), r"tables\[0\] must be an object"),
    (lambda r: r["tables"][0]["rows"].append(["a", *[5] * len(r["tables"][0]["columns"])]), r"must be a pair"),
    (lambda r: r["tables"][0]["rows"].append(7), r"rows\[\d+\] must be a list"),
    (lambda r: r.pop("source"), r"field 'source' must be a string"),
    (lambda r: r.pop("note"), r"field 'note' must be a string"),
    (lambda r: r["tables"][0]["columns"].__setitem__(0, 3), r"tables\[0\]\.columns\[0\] must be a one-line string"),
    (lambda r: r["tables"][0]["columns"].__setitem__(0, "a|b"), r"columns\[0\] must be a one-line string without '\|'"),
    (lambda r: r["tables"][0].update(title="two\nlines"), r"tables\[0\]\.title must be a one-line string"),
])
def test_a_malformed_paper_reference_is_named(tmp_path, edit, words):
    ref = json.loads(PAPER.read_text())
    edit(ref)
    (tmp_path / "p.json").write_text(json.dumps(ref))
    with pytest.raises(ValueError, match=r"p\.json: .*" + words):
        load_paper_reference(tmp_path / "p.json")


def test_cells_are_mean_and_std_over_seeds(make_submission_dict):
    sub = make_submission_dict()
    x = np.mean(sub["normalized_scores"], axis=1)  # each seed's mean over its episodes, computed here
    np.testing.assert_allclose(seed_scores(sub), x)
    text = build_markdown([sub], load_paper_reference(PAPER))
    assert f"| eor/gridworld/random-v0 | {x.mean():.1f} ± {x.std():.1f} (n=3) |" in text
    assert "1k steps, 50 rollouts, dynamics: true" in text


def _run(*argv):
    return main([str(a) for a in argv])


def test_cli_round_trip(tmp_path, monkeypatch, capsys):
    """evaluate -> submit -> build -> check, in a fresh project folder, with a user's own policy module."""
    (tmp_path / "leaderboard" / "submissions").mkdir(parents=True)
    shutil.copy(PAPER, tmp_path / "leaderboard" / "paper_reference.json")
    (tmp_path / "my_agent_mod.py").write_text(
        "from eor_envs.gridworld import optimal_policy\n"
        "class Agent:\n    def act(self, obs):\n        return optimal_policy(obs)\nagent = Agent()\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for seed in (0, 1):
        assert _run("evaluate", "--policy", "my_agent_mod:agent", "--env", "eor/GridWorld-v0",
                    "--dataset", "eor/gridworld/random-v0", "--episodes", 6, "--seeds", seed,
                    "--json", f"seed{seed}.json", "--no-progress") == 0
    out = capsys.readouterr().out
    assert "normalized score" in out and "wrote seed1.json" in out
    submit = ["submit", "--results", "seed0.json", "seed1.json", "--algorithm", "My Agent", "--track",
              "gridworld", "--code-version", "git:0123abc", "--gradient-steps", 5000, "--rollouts-collected",
              200, "--dynamics", "true", "--hardware", "CPU 1 core", "--date", "2026-02-03"]
    assert _run(*submit) == 0
    path = tmp_path / "leaderboard" / "submissions" / "gridworld__gridworld-random-v0__my-agent.json"
    sub = json.loads(path.read_text())
    assert sub["seeds"] == [0, 1] and file_name(sub) == path.name
    assert _run(*submit) == 2  # the cell exists: refused without --replace
    assert "pass --replace" in capsys.readouterr().err
    assert _run(*submit, "--replace") == 0
    # another cell spelling the algorithm otherwise would make the build refuse the folder: submit refuses first
    other = {**sub, "algorithm": "MY AGENT", "dataset_id": "eor/gridworld/noisy-optimal-v0"}
    other_path = path.parent / file_name(other)
    other_path.write_text(json.dumps(other))
    assert _run(*submit, "--replace") == 2
    assert "is spelled 'MY AGENT' in another submission; use that spelling" in capsys.readouterr().err
    assert json.loads(path.read_text()) == sub  # left as it was
    other_path.unlink()
    # a name that differs only in punctuation gives the same file: refused, even with --replace, naming the other
    twin = [*submit[:submit.index("--algorithm") + 1], "My-Agent", *submit[submit.index("--algorithm") + 2:]]
    assert _run(*twin, "--replace") == 2
    assert "holds the submission of 'My Agent', whose name gives the same file as 'My-Agent'" in \
        capsys.readouterr().err and json.loads(path.read_text()) == sub
    # anywhere but a checkout's root: refused, and no stray leaderboard/ is made there
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert _run(*[tmp_path / a if str(a).startswith("seed") else a for a in submit]) == 2
    assert "no submissions directory leaderboard/submissions under" in capsys.readouterr().err
    assert _run("leaderboard", "build") == 2 and not any(elsewhere.iterdir())
    assert "run from the root of your eor checkout (where leaderboard/ is) or pass --submissions-dir" in \
        capsys.readouterr().err
    monkeypatch.chdir(tmp_path)
    assert _run("leaderboard", "build", "--check") == 1  # no leaderboard.md yet: stale
    assert _run("leaderboard", "build") == 0
    assert _run("leaderboard", "build", "--check") == 0
    text = (tmp_path / "leaderboard.md").read_text()
    assert "| Dataset | My Agent |" in text and "(n=2)" in text and "git:0123abc" in text
    assert _run("leaderboard", "validate") == 0
    # A hand-edited score is caught by validate and by build.
    sub["normalized_scores"][0][0] += 1.0
    path.write_text(json.dumps(sub))
    assert _run("leaderboard", "validate") == 1
    assert _run("leaderboard", "build") == 2
    assert "normalized_scores[0][0]" in capsys.readouterr().err


def test_cli_evaluate_json_to_stdout(capsys):
    assert _run("evaluate", "--policy", "eor_envs.gridworld.values:optimal_policy", "--env",
                "eor/GridWorld-v0", "--episodes", 3, "--json", "-", "--no-progress") == 0
    d = json.loads(capsys.readouterr().out)
    assert np.array(d["normalized_scores"]).shape == (1, 3)


def test_cli_errors_are_exit_code_2(capsys):
    assert _run("evaluate", "--policy", "nope_mod:x", "--env", "eor/GridWorld-v0", "--no-progress") == 2
    assert "cannot import module" in capsys.readouterr().err
    assert _run("evaluate", "--policy", "eor_envs.gridworld.values:optimal_policy",
                "--env", "eor/GridWorldRollout-v0", "--no-progress") == 2


@pytest.mark.parametrize("command", ["submit", "leaderboard"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0 and command in capsys.readouterr().out


def test_mujoco_submission_lands_in_its_track(hopper_dataset, make_submission_dict):
    from eor_envs.evaluation import evaluate
    from eor_envs.leaderboard import make_submission
    r = evaluate(lambda o: np.zeros((len(o), 3)), dataset_id=hopper_dataset, episodes=2, seeds=[0, 1])
    sub = make_submission([r.to_dict()], "MOPO", "mujoco-learned", "v1", 1000, 5000, "learned", "CPU",
                          date="2026-01-01")
    text = build_markdown([sub, make_submission_dict()], load_paper_reference(PAPER))
    learned = text.split("## MuJoCo, learned dynamics")[1].split("## MuJoCo, model-free")[0]
    x = seed_scores(sub)
    assert f"| eor/hopper/medium-v0 | {x.mean():.1f} ± {x.std():.1f} (n=2) |" in learned
    assert text.count("_No submissions yet._") == 2  # oracle and model-free


def test_cli_refusals_name_the_real_cause(tmp_path, monkeypatch, capsys):
    """A submission given as --results, a result too large to submit, grid-world results on a MuJoCo track and a
    directory as --output are each named as such, with the command and action that refused them."""
    (tmp_path / "leaderboard" / "submissions").mkdir(parents=True)
    shutil.copy(PAPER, tmp_path / "leaderboard" / "paper_reference.json")
    monkeypatch.chdir(tmp_path)
    assert _run("evaluate", "--policy", "eor_envs.gridworld:optimal_policy", "--env", "eor/GridWorld-v0",
                "--episodes", 3, "--json", "eval.json", "--no-progress") == 0
    submit = ["submit", "--results", "eval.json", "--algorithm", "Mine", "--track", "gridworld", "--code-version",
              "v1", "--gradient-steps", 1, "--rollouts-collected", 1, "--dynamics", "true", "--hardware", "CPU"]
    on_track = submit.index("gridworld")
    assert _run(*submit[:on_track], "mujoco-oracle", *submit[on_track + 1:]) == 2
    assert ("eor submit: error: field 'track': results on eor/GridWorld-v0 belong to the 'gridworld' track, not "
            "'mujoco-oracle'") in capsys.readouterr().err
    assert _run(*submit, "--dataset", "eor/hopper/medium-v0") == 2
    assert ("field 'dataset_id': 'eor/hopper/medium-v0' is evaluated on 'Hopper-v5', but the results are on "
            "'eor/GridWorld-v0'") in capsys.readouterr().err
    assert _run(*submit) == 0
    capsys.readouterr()
    written = tmp_path / "leaderboard" / "submissions" / "gridworld__mu0__mine.json"
    assert _run(*submit[:2], written, *submit[3:], "--replace") == 2
    assert "is a leaderboard submission, not an `eor evaluate --json` result" in capsys.readouterr().err
    big = tmp_path / "big.json"
    big.write_text(" " * 8_000_001 + "{}")
    assert _run(*submit[:2], big, *submit[3:]) == 2
    assert ("big.json is 8,000,003 bytes, more than a submission may be (8,000,000): a submission holds at most "
            "100 seeds and 100,000 episodes in all") in capsys.readouterr().err
    (tmp_path / "out").mkdir()
    assert _run("leaderboard", "build", "--output", "out") == 2
    assert capsys.readouterr().err.startswith("eor leaderboard build: error: --output out is a directory")
    assert not any((tmp_path / "out").iterdir()) and not list(tmp_path.glob(".*.tmp"))
    # a build from another directory says which one it was built from
    subs = tmp_path / "mine"
    shutil.copytree(tmp_path / "leaderboard" / "submissions", subs)
    assert _run("leaderboard", "build", "--submissions-dir", "mine", "--output", "mine.md") == 0
    assert "Generated by `eor leaderboard build` from `mine/`" in (tmp_path / "mine.md").read_text()


def test_a_draft_outside_the_board_is_valid_whatever_its_name(tmp_path, make_submission_dict, capsys):
    sub = make_submission_dict()
    board = tmp_path / "subs"
    board.mkdir()
    draft = tmp_path / "draft.json"
    draft.write_text(json.dumps(sub))
    assert _run("leaderboard", "validate", "--submissions-dir", board, draft) == 0
    assert f"(its content is valid; in {board} it must be named {file_name(sub)})" in capsys.readouterr().out
    misnamed = board / "draft.json"
    misnamed.write_text(json.dumps(sub))  # on the board, the name is part of the entry
    assert _run("leaderboard", "validate", "--submissions-dir", board, misnamed) == 1
    assert f"its content names the file {file_name(sub)!r}; rename it" in capsys.readouterr().err


def test_columns_with_fewer_than_three_seeds_follow_the_ranked_ones(make_submission_dict):
    """A single lucky seed does not head the table: it follows every column with >= 3 seeds per cell."""
    ranked = make_submission_dict(algorithm="Steady")  # 3 seeds, each set to score 50 below
    ranked["normalized_scores"] = [[50.0] * 4] * 3
    lucky = make_submission_dict(algorithm="Lucky", seeds=[0], normalized_scores=[[99.0] * 4])
    text = build_markdown([lucky, ranked], load_paper_reference(PAPER))
    assert "| Dataset | Steady | Lucky |" in text
    assert "**50.0** [50.0, 50.0] |" in text and "**99.0** [99.0, 99.0], unranked: n < 3 |" in text
    # with a third seed it ranks, and heads the table on its score
    lucky.update(seeds=[0, 1, 2], normalized_scores=[[99.0] * 4] * 3)
    assert "| Dataset | Lucky | Steady |" in build_markdown([lucky, ranked], load_paper_reference(PAPER))
