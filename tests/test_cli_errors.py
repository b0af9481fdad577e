"""Bad input to the `eor` command gets a clear error naming the problem, exit code 2, no traceback, and
nothing written: counts refused by argparse before any run starts, user errors raised deep in a command
reported by `eor_envs.cli.main`, and paths checked before the work that would write to them."""

from __future__ import annotations

import argparse
import re

import pytest

from eor_envs.cli import SEED_MAX, count, main, nonnegative, seed


@pytest.mark.parametrize("argv, message", [
    (["--epochs", "0"], "argument --epochs: must be >= 1, got 0"),  # 0 once meant "the preset's default"
    (["--seeds", "-1"], "argument --seeds: must be >= 1, got -1"),
    (["--k", "-1"], "argument --k: must be >= 1, got -1"),
    (["--hidden", "x"], "argument --hidden: expected an integer, got 'x'"),
    (["--ravl-critics", "1"], "argument --ravl-critics: must be >= 2, got 1"),
    (["--ravl-eta", "nan"], "argument --ravl-eta: must be a finite number >= 0, got nan"),
    (["--agents", "sac,foo"], "argument --agents: unknown agent(s) 'foo': choose from sac,oracle,ravl"),
    (["--agents", "sac,sac"], "an agent is named twice"),
])
def test_reproduce_refuses_bad_counts_before_any_run_starts(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "gridworld", "--out", str(tmp_path / "runs"), *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_two_actions_of_reproduce_are_refused_not_one_ignored(tmp_path, capsys):
    assert main(["reproduce", "gridworld", "--summarize", "--probe", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "--summarize and --probe are separate actions" in capsys.readouterr().err


def test_ctrl_c_is_reported_in_one_line_with_the_unix_exit_code(monkeypatch, capsys):
    import agents.reproduce

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(agents.reproduce, "reproduce_gridworld", interrupted)
    assert main(["reproduce", "gridworld"]) == 130
    assert capsys.readouterr().err == ("eor reproduce: interrupted (started again, it resumes from its last "
                                       "checkpoint)\n")


def test_reading_views_name_a_missing_run_directory(tmp_path, capsys):
    for view in ("--summarize", "--verdicts"):
        assert main(["reproduce", "gridworld", view, "--out", str(tmp_path / "nowhere")]) == 2
        # a command's own refusal reads like argparse's: "eor COMMAND: error: ...", exit 2
        assert re.match("eor reproduce: error: no run directory .*nowhere", capsys.readouterr().err)


def test_a_user_error_deep_in_a_command_is_reported_without_a_traceback(tmp_path, capsys, monkeypatch):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(bytes(range(256)))
    assert main(["model", "eval", "--model", str(junk)]) == 2
    err = capsys.readouterr().err
    assert "junk.pt is not an eor learned-model file" in err and "Traceback" not in err
    assert main(["datasets", "info", "eor/nope-v0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("eor datasets info: error: unknown eor dataset id 'eor/nope-v0'") and "EOR_TRACEBACK=1" in err
    monkeypatch.setenv("EOR_TRACEBACK", "1")  # the traceback, for whoever debugs it
    with pytest.raises(ValueError, match="unknown eor dataset id"):
        main(["datasets", "info", "eor/nope-v0"])


def test_paths_are_checked_before_the_work(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    rc = main(["evaluate", "--policy", "eor_envs.gridworld.values:optimal_policy", "--env", "eor/GridWorld-v0",
               "--episodes", "2", "--no-progress", "--json", str(tmp_path / "adir")])
    out, err = capsys.readouterr()
    assert rc == 2 and "is a directory" in err and "normalized score" not in out  # refused, not evaluated first
    rc = main(["evaluate", "--policy", "eor_envs.gridworld.values:optimal_policy", "--env", "eor/GridWorld-v0",
               "--episodes", "2", "--no-progress", "--json", ""])
    out, err = capsys.readouterr()
    assert rc == 2 and "--json is empty" in err and "normalized score" not in out  # not "nothing written, exit 0"
    (tmp_path / "afile").write_text("x")
    for argv, words in ((["model", "train", "--dataset", "eor/hopper/medium-v0", "--out", str(tmp_path / "adir")],
                         "--out"),  # refused before the training, whose checkpoint would sit beside it
                        (["model", "train", "--dataset", "eor/hopper/medium-v0", "--out", str(tmp_path / "m.pt"),
                          "--checkpoint", str(tmp_path / "afile" / "c.ckpt")], "afile is a file"),
                        (["model", "eval", "--model", str(tmp_path / "none.pt"), "--json", str(tmp_path / "adir")],
                         "--json"),
                        # before the probes (minutes each; the run named here is not even there)
                        (["train", "--probe", str(tmp_path / "norun"), "--json", str(tmp_path / "adir")], "--json"),
                        (["train", "--plot", str(tmp_path / "norun"), "--figure", str(tmp_path / "afile" / "f.png")],
                         "--figure")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert words in err and ("is a directory" in err or "is a file" in err), err
    assert not (tmp_path / "m.pt").exists()
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path / "none")]) == 2
    assert "no submissions directory" in capsys.readouterr().err
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path / "adir")]) == 0
    assert "nothing to validate" in capsys.readouterr().out
    # a path that is no file is the command's bad input (exit 2), not a validator's FAIL (exit 1)
    assert main(["leaderboard", "validate", "--submissions-dir", str(tmp_path / "adir"), str(tmp_path / "n.json")]) == 2
    assert "eor leaderboard validate: error: " in (err := capsys.readouterr().err) and "n.json: no such file" in err


def test_the_argument_types():
    assert count()("3") == 3 and count(2)("2") == 2 and nonnegative("0") == 0.0 and nonnegative("1e-3") == 1e-3
    assert seed()("0") == 0 and seed()(str(SEED_MAX)) == SEED_MAX
    for parse, text in ((count(), "0"), (count(2), "1"), (count(), "1.5"), (nonnegative, "-1"),
                        (nonnegative, "inf"), (nonnegative, "x"), (seed(), "-1"), (seed(), str(SEED_MAX + 1)),
                        (seed(), "99999999999999999999")):
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)


def test_train_refuses_repeated_seeds_and_views_without_their_partner(tmp_path, capsys):
    base = ["train", "bc", "--dataset", "eor/hopper/random-v0", "--out", str(tmp_path / "runs")]
    assert main([*base, "--seeds", "1", "1"]) == 2
    assert "eor train: error: --seeds names a seed twice" in capsys.readouterr().err  # the README's form
    for flag, value, message in (("--epochs", "0", "must be >= 1, got 0"), ("--k", "-1", "must be >= 1, got -1"),
                                 ("--eta", "nan", "must be a finite number >= 0, got nan")):
        with pytest.raises(SystemExit):  # argparse's refusal, before any run starts (as eor reproduce's)
            main([*base, flag, value])
        assert f"argument {flag}: {message}" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*base, "--seeds", "-1"])
    assert "argument --seeds: must be >= 0, got -1" in capsys.readouterr().err
    assert main([*base, "--json", str(tmp_path / "p.json")]) == 2
    assert "--json goes with --probe" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "p.json").exists()


def test_evaluate_names_an_unknown_eor_id_apart_from_a_training_env(capsys):
    policy = ["--policy", "eor_envs.gridworld.values:optimal_policy", "--no-progress"]
    assert main(["evaluate", *policy, "--env", "eor/Foo-v0"]) == 2
    assert "unknown env id 'eor/Foo-v0'" in capsys.readouterr().err
    assert main(["evaluate", *policy, "--env", "eor/GridWorldRollout-v0"]) == 2
    assert "is a training env" in capsys.readouterr().err


def test_a_bad_paper_reference_file_is_named(tmp_path, capsys):
    (tmp_path / "subs").mkdir()
    (tmp_path / "bad.json").write_text("garbage")
    assert main(["leaderboard", "build", "--paper-reference", str(tmp_path / "bad.json"),
                 "--submissions-dir", str(tmp_path / "subs"), "--output", str(tmp_path / "lb.md")]) == 2
    assert "bad.json: not a paper-reference JSON file" in capsys.readouterr().err
    assert not (tmp_path / "lb.md").exists()


def test_model_train_refuses_a_non_mujoco_dataset_and_more_elites_than_members(tmp_path, capsys):
    assert main(["model", "train", "--dataset", "eor/gridworld/random-v0", "--out", str(tmp_path / "m.pt")]) == 2
    assert "not a MuJoCo dataset id" in capsys.readouterr().err
    assert main(["model", "train", "--dataset", "eor/hopper/medium-v0", "--members", "3", "--elites", "5",
                 "--out", str(tmp_path / "m.pt")]) == 2
    assert "need 1 <= num_elites <= num_members, got 5 elites of 3 members" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("flag", [["--epochs", "3"], ["--no-resume"], ["--agents", "sac"], ["--manual-grad"]])
def test_the_study_refuses_flags_it_would_ignore(tmp_path, capsys, flag):
    assert main(["reproduce", "gridworld", "--preset", "study", "--out", str(tmp_path), *flag]) == 2
    assert f"{flag[0]} would be ignored" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing started


@pytest.mark.parametrize("argv, message", [
    (["model", "eval", "--starts", "0"], "eor model eval: error: argument --starts: must be >= 1, got 0"),
    (["model", "eval", "--horizons", "1", "0"], "eor model eval: error: argument --horizons: must be >= 1, got 0"),
    (["model", "train", "--dataset", "eor/hopper/medium-v0", "--members", "0"],
     "eor model train: error: argument --members: must be >= 1, got 0"),
])
def test_model_commands_refuse_bad_counts_by_their_flags(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_model_commands_report_in_the_cli_form(tmp_path, capsys):
    """`eor model ...: error: ...`, as every command: a directory given as the model is named as one."""
    assert main(["model", "eval", "--model", str(tmp_path)]) == 2
    assert f"eor model eval: error: {tmp_path} is a directory, not a learned model file" in capsys.readouterr().err
    assert main(["model", "train", "--dataset", "eor/gridworld/random-v0", "--out", str(tmp_path / "m.pt")]) == 2
    assert capsys.readouterr().err.startswith("eor model train: error: eor/gridworld/random-v0: not a MuJoCo")


def test_seed_numbers_given_to_reproduce_get_the_count_message(tmp_path, capsys):
    """`--seeds 0 1 2`, copied from `eor train`, is named as seed numbers, not refused for its 0."""
    with pytest.raises(SystemExit):
        main(["reproduce", "gridworld", "--out", str(tmp_path / "runs"), "--seeds", "0", "1", "2"])
    assert "--seeds is a count here: N seeds per agent, seeds 0 .. N-1 (got 0 1 2" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "gridworld", "--out", str(tmp_path / "runs"), "--seeds", "0"])
    assert "argument --seeds: must be >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["reproduce", "gridworld"], ["train", "bc", "--dataset", "eor/hopper/medium-v0"]])
def test_an_out_directory_that_is_a_file_is_refused_up_front(tmp_path, capsys, command):
    (tmp_path / "taken").write_text("x")
    for out in ("taken", "taken/runs"):
        with pytest.raises(SystemExit) as exit_:
            main([*command, "--out", str(tmp_path / out)])
        assert exit_.value.code == 2
        assert f"argument --out: {tmp_path / 'taken'} is a file, not a directory" in capsys.readouterr().err


def test_rollouts_for_a_model_free_algorithm_are_refused_even_at_their_default(tmp_path, capsys):
    assert main(["train", "bc", "--dataset", "eor/hopper/medium-v0", "--rollouts", "50000",
                 "--out", str(tmp_path)]) == 2
    assert "eor train: error: bc is model-free (no rollouts): --rollouts not applicable" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_ravl_flags_without_ravl_are_refused_not_ignored(tmp_path, capsys):
    assert main(["reproduce", "gridworld", "--agents", "sac", "--ravl-eta", "5", "--out", str(tmp_path)]) == 2
    assert "--ravl-eta: --agents sac runs no RAVL, so it would be ignored" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("argv, message", [
    (["reproduce", "gridworld", "--summarize", "--grid"], "--compare, --grid and --findings go with --verdicts"),
    (["reproduce", "gridworld", "--summarize", "--epochs", "70"], "--summarize does not read --epochs: it would"),
    (["reproduce", "gridworld", "--probe", "r", "--figures", "f"], "--probe does not read --figures"),
    (["reproduce", "gridworld", "--plot", "r", "--seeds", "3", "--k", "5"], "--plot does not read --k, --seeds: they"),
    (["reproduce", "gridworld", "--verdicts", "--preset", "paper"], "--verdicts does not read --preset"),
    (["reproduce", "gridworld", "--figures", "f"], "--preset demo does not read --figures"),
    (["reproduce", "gridworld", "--pending", "--preset", "paper"], "--pending does not read --preset"),
    (["reproduce", "gridworld", "--preset", "study", "--figures", "f"], "--preset study does not read --figures"),
    (["train", "--summarize", "--epochs", "70"], "--summarize does not read --epochs: it would be ignored"),
    (["train", "--probe", "r", "--out", "o"], "--probe does not read --out"),
    (["train", "--plot", "r", "--probe-starts", "5"], "--plot does not read --probe-starts"),
    (["train", "--archive", "r", "--figure", "f.png"], "--archive does not read --figure"),
    (["train", "bc", "--dataset", "eor/hopper/medium-v0", "--archive-dir", "a"],
     "training an agent does not read --archive-dir"),
    (["train", "ravl", "--summarize"], "--summarize is a command of its own (it trains nothing): an algorithm"),
])
def test_a_flag_its_action_does_not_read_is_refused_not_ignored(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)  # relative paths above: nothing may appear here
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_flag_given_at_its_default_is_not_refused(tmp_path, capsys):
    """Only a value other than the default counts as given: `--out` at its default beside --summarize reads it."""
    (tmp_path / "runs").mkdir()
    assert main(["reproduce", "gridworld", "--summarize", "--out", str(tmp_path / "runs"), "--preset", "demo"]) == 0
    assert main(["train", "--summarize", "--archive-dir", str(tmp_path / "none"), "--epochs", "50"]) == 2
    assert "--summarize: no archive at" in capsys.readouterr().err
