"""The study runner: distinct runs, exclusive claims shared by workers, stale claims taken over,
finished runs skipped; scores for the goal-position factor."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, replace

import numpy as np
import pytest

import agents.study_runner as study_runner
from agents.gridworld import GridRunSpec
from agents.gridworld_diagnostics import normalized_score
from agents.gridworld_study import MAIN, group_of, study_specs
from agents.reproduce import build_specs
from agents.study_claims import claim_next
from agents.study_runner import pending_report, select
from eor_envs.cli import build_parser
from eor_envs.gridworld.core import GridWorldParams, optimal_actions, sample_starts
from eor_envs.gridworld.values import undiscounted_return


def test_every_study_run_has_its_own_directory_and_group():
    specs = study_specs()
    names = [s.run_name for _, s in specs]
    assert len(names) == len(set(names))
    assert {g for g, _ in specs} == {"main-k5", "goal-2,4", "k10", "ravl-sweep", "entropy", "factors",
                                       "alpha", "retain", "paper", "k10-sweep", "corl", "alpha-eta"}
    for group, spec in specs:
        assert group_of(spec.run_name) == group
    assert all(group_of(replace(s, seed=0).run_name) == "main-k5" for s in MAIN)  # the demo's runs
    assert group_of("something_else") == "other"


def test_every_study_setting_has_3_seeds():
    from agents.gridworld_study import GRID_ETA, GRID_N, K10

    specs = study_specs()
    names = {s.run_name for _, s in specs} | {s.run_name for s in MAIN}  # the demo's seed-0 runs
    for n in GRID_N:
        for eta in GRID_ETA:
            assert {replace(K10, num_critics=n, eta=eta, seed=seed).run_name for seed in (0, 1, 2)} <= names
    short = {replace(spec, seed=0).run_name for group, spec in specs
             if not {replace(spec, seed=seed).run_name for seed in (0, 1, 2)} <= names}
    assert not short, short


def test_the_added_seeds_come_last_seed_1_of_every_setting_first():
    from agents.gridworld_study import (
        MORE_SEEDS,
        THREE_SEEDS,
        alpha_eta_specs,
        corl_specs,
        planned_specs,
        seed_fill_specs,
    )

    base = planned_specs()
    base += seed_fill_specs(base, MORE_SEEDS, seed_major=False)
    base += corl_specs() + alpha_eta_specs()  # new questions, claimed before the filled seeds of answered ones
    added = seed_fill_specs(base, THREE_SEEDS)
    assert added and study_specs()[:len(base) + len(added)] == base + added
    seeds = [s.seed for _, s in added]
    assert seeds == sorted(seeds, key=(1, 2, 0).index)
    assert {g for g, _ in added} <= set(THREE_SEEDS)
    assert seed_fill_specs(base + added, THREE_SEEDS) == []  # nothing left to add once they are listed
    pairs = [(s.seed, s.eta) for _, s in alpha_eta_specs()]  # one pair per seed: equal seeds at any stop
    assert pairs == [(seed, eta) for seed in range(3, 8) for eta in (0.0, 0.001)]


def test_group_major_seed_fill_goes_group_by_group_seed_1_first():
    from agents.gridworld_study import MORE_SEEDS, planned_specs, seed_fill_specs

    base = planned_specs()
    added = seed_fill_specs(base, MORE_SEEDS, seed_major=False)
    assert added and {s.seed for _, s in added} == {1, 2}
    keys = [(MORE_SEEDS.index(g), s.seed) for g, s in added]
    assert keys == sorted(keys)
    assert seed_fill_specs(base + added, MORE_SEEDS, seed_major=False) == []


def test_the_paper_group_runs_are_runs_of_preset_paper():
    argv = ["reproduce", "gridworld", "--preset", "paper"]
    args = build_parser(argv).parse_args(argv)
    preset = {s.run_name for s in build_specs(args)}
    paper = [s.run_name for g, s in study_specs() if g == "paper"]
    assert paper and set(paper) <= preset


def test_labels_name_an_ensemble_away_from_table_8s_two_critics():
    assert GridRunSpec(agent="oracle", k=10).label == "SAC-OraclePatch [k=10]"
    assert GridRunSpec(agent="oracle", k=10, num_critics=3).label == "SAC-OraclePatch (N=3, eta=0) [k=10]"
    assert GridRunSpec(agent="sac", k=5, num_critics=2, eta=0.5).label == "SAC (N=2, eta=0.5) [k=5]"
    assert GridRunSpec(agent="ravl", k=5, num_critics=10, eta=1).label == "RAVL (N=10, eta=1) [k=5]"
    assert all(s.label.startswith(("SAC [", "SAC-OraclePatch [", "RAVL (")) for _, s in study_specs())


def test_manual_grad_runs_are_named_and_configured_apart():
    from agents.gridworld import sac_config_for

    argv = ["reproduce", "gridworld", "--agents", "ravl", "--manual-grad"]
    spec, = build_specs(build_parser(argv).parse_args(argv))
    plain, = build_specs(build_parser(argv[:-1]).parse_args(argv[:-1]))
    assert spec.run_name == plain.run_name + "_mg" and replace(spec, manual_grad=False) == plain
    assert sac_config_for(spec).manual_critic_grad and not sac_config_for(plain).manual_critic_grad


def test_corl_runs_are_named_and_configured_apart():
    from agents.gridworld import sac_config_for

    argv = ["reproduce", "gridworld", "--agents", "ravl", "--corl"]
    spec, = build_specs(build_parser(argv).parse_args(argv))
    plain, = build_specs(build_parser(argv[:-1]).parse_args(argv[:-1]))
    assert spec.run_name == plain.run_name + "_corl" and replace(spec, corl=False) == plain
    assert ("_corl", " CORL order+init") in spec.variant_tags()
    cfg, plain_cfg = sac_config_for(spec), sac_config_for(plain)
    assert (cfg.update_order, cfg.corl_init) == ("alpha-first", True)
    assert (plain_cfg.update_order, plain_cfg.corl_init) == ("critic-first", False)
    assert GridRunSpec.from_json(json.loads(json.dumps(asdict(spec)))) == spec


def test_fixed_alpha_runs_are_named_and_configured_apart():
    from agents.gridworld import sac_config_for

    spec = GridRunSpec(alpha=0.1)
    assert spec.run_name.endswith("_a0.1") and spec.run_name != GridRunSpec().run_name
    cfg = sac_config_for(spec)
    assert not cfg.auto_alpha and cfg.init_alpha == pytest.approx(0.1)
    assert sac_config_for(GridRunSpec()).auto_alpha
    with pytest.raises(ValueError, match="alpha"):
        GridRunSpec(alpha=0.0)
    soft = GridRunSpec(agent="oracle", alpha=0.1, soft_patch=True)
    assert soft.run_name.endswith("_a0.1_psoft")
    assert GridRunSpec(buffer_retain_epochs=50).run_name.endswith("_ret50")
    varied = [GridRunSpec(**{f: v}) for f, v in (("layers", 2), ("lr", 1e-3), ("batch_size", 128),
                                                  ("patch_every", 100))]
    assert len({s.run_name for s in varied} | {GridRunSpec().run_name}) == len(varied) + 1
    from dataclasses import asdict
    for spec in (soft, GridRunSpec(goal=(2.0, 4.0), buffer_retain_epochs=50, bf16=True)):
        stored = json.loads(json.dumps({**asdict(spec), "label": spec.label, "device": "cpu"}))  # as spec.json
        assert GridRunSpec.from_json(stored) == spec
    with pytest.raises(ValueError, match="soft_patch"):
        GridRunSpec(agent="sac", soft_patch=True)


def test_pending_lists_unfinished_study_runs_in_claim_order(tmp_path):
    specs = [s for _, s in study_specs()]
    first, second = specs[0], specs[1]
    lines = pending_report(tmp_path).splitlines()
    assert lines[0].startswith(f"{len(specs)} of {len(specs)} ")
    assert lines[1].endswith(first.run_name) and "0/" in lines[1] and "waiting" in lines[1]
    done = tmp_path / first.run_name
    done.mkdir()
    (done / "metrics.csv").write_text("epoch\n" + "".join(f"{e}\n" for e in range(1, first.epochs + 1)))
    (done / "history.pt").write_bytes(b"x")
    half = tmp_path / second.run_name
    half.mkdir()
    (half / "metrics.csv").write_text("epoch\n1\n2\n")
    assert claim_next(tmp_path, [second]) == second  # this process holds the claim: running
    lines = pending_report(tmp_path).splitlines()
    assert lines[0].startswith(f"{len(specs) - 1} of {len(specs)} ")
    assert all(not line.endswith(first.run_name) for line in lines)
    assert lines[1].endswith(second.run_name) and f"2/{second.epochs}" in lines[1] and "running" in lines[1]


def _write_run(run_dir, epochs: int, finished: bool = True):
    run_dir.mkdir(parents=True)
    (run_dir / "metrics.csv").write_text("epoch\n" + "".join(f"{e}\n" for e in range(1, epochs + 1)))
    if finished:
        (run_dir / "history.pt").write_bytes(b"x")


def _finish(spec, out):
    """A finished run's files, as run_gridworld leaves them (for a fake trainer)."""
    (out / spec.run_name / "history.pt").write_bytes(b"x")
    (out / spec.run_name / "metrics.csv").write_text("epoch\n" + "\n".join(map(str, range(1, spec.epochs + 1))))


def test_runs_finished_in_the_archive_are_neither_pending_nor_trained_again(tmp_path, monkeypatch):
    """A machine whose runs/ was lost: the runs archived in results/gridworld count as finished; one the
    archive holds only part of is listed (it starts over: an archive keeps no checkpoint)."""
    out, archive = tmp_path / "runs", tmp_path / "results"
    alpha = [s for g, s in study_specs() if g == "alpha"]
    _write_run(archive / alpha[0].run_name, alpha[0].epochs)
    _write_run(archive / alpha[1].run_name, 3, finished=False)
    lines = pending_report(out, ["alpha"], finished_in=archive).splitlines()
    assert lines[0].startswith(f"{len(alpha) - 1} of {len(alpha)} ")
    assert [line.split()[4] for line in lines[1:-2]] == [s.run_name for s in alpha[1:]]
    assert lines[1].endswith(f"{alpha[1].run_name}  (archived: 3 epochs, no checkpoint)")
    assert lines[-2] == f"(1 finished in the archive {archive}/ are not listed)"
    assert lines[-1].startswith("(no time estimate")  # these fake runs have no spec.json or wall_s
    assert len(pending_report(out, ["alpha"]).splitlines()) == len(alpha) + 1  # no archive: all listed

    trained = []
    def train(spec, out, **kwargs):
        trained.append(spec)
        _finish(spec, out)

    monkeypatch.setattr(study_runner, "run_gridworld", train)
    assert study_runner.run_worker(out, only=["alpha"], finished_in=archive) == len(alpha) - 1
    assert trained == alpha[1:]
    argv = ["reproduce", "gridworld", "--pending", "--only", "alpha", "--out", str(out)]
    assert build_parser(argv).parse_args(argv).finished_in == "results/gridworld"  # the repository's archive


def test_workers_and_runs_take_the_thread_count_given(tmp_path, monkeypatch, capsys):
    """`--threads T`: each run a study worker trains gets T torch threads; a count below 1 is refused."""
    seen = []
    def train(spec, out, **kwargs):
        seen.append(kwargs["threads"])
        _finish(spec, out)

    monkeypatch.setattr(study_runner, "run_gridworld", train)
    first = study_specs()[0][1].run_name
    assert study_runner.run_worker(tmp_path, only=[first], threads=2) == 1 and seen == [2]
    for flag in ("--threads", "--jobs"):
        argv = ["reproduce", "gridworld", "--preset", "study", "--out", str(tmp_path / "x"), flag, "0"]
        with pytest.raises(SystemExit):
            build_parser(argv).parse_args(argv)
        assert f"argument {flag}: must be >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_pending_into_a_closed_pipe_exits_quietly(tmp_path):
    """`eor reproduce gridworld --pending | head`: the reader is gone before the report is written."""
    read, write = os.pipe()
    os.close(read)  # every write now fails with EPIPE (Python ignores SIGPIPE)
    try:
        proc = subprocess.run([sys.executable, "-m", "eor_envs.cli", "reproduce", "gridworld", "--pending",
                               "--out", str(tmp_path)], stdout=write, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    finally:
        os.close(write)
    assert proc.returncode == 141, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


def test_kill_of_a_study_worker_ends_the_children_training_its_runs(tmp_path):
    """`kill PID` of `eor reproduce gridworld --preset study --jobs 2` must not leave its pool's processes
    training: a later worker would take their claims over and two processes would write one run."""
    proc = subprocess.Popen([sys.executable, "-m", "eor_envs.cli", "reproduce", "gridworld", "--preset", "study",
                             "--jobs", "2", "--only", "k10-sweep", "--out", str(tmp_path),
                             "--finished-in", "none"],  # runs the archive holds would be skipped
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(claims := list(tmp_path.glob("*/claim"))) < 2:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()  # before reading its stderr, which would otherwise block while it runs
            pytest.fail(f"the study did not start two runs: {proc.communicate()[1]}")
        time.sleep(0.2)
    time.sleep(0.5)  # both claims written in full
    children = [json.loads(c.read_text())["pid"] for c in claims]
    assert proc.pid not in children
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) != 0

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.monotonic() + 30
    while any(alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [pid for pid in children if alive(pid)]
    for pid in left:  # do not leave them training on the machine if the test fails
        os.kill(pid, signal.SIGKILL)
    assert not left, f"worker processes {left} outlived the killed study"


def test_only_selects_by_group_or_run_name_pattern_in_study_order(tmp_path):
    specs = study_specs()
    alpha = [s for g, s in specs if g == "alpha"]
    ret50 = [s for _, s in specs if s.run_name.endswith("_ret50")]
    assert alpha and ret50
    assert [s for _, s in select(specs, ["alpha"])] == alpha
    both = [s for _, s in select(specs, ["alpha", "*_ret50"])]
    assert both == [s for _, s in specs if s in alpha or s in ret50]  # study order, each once
    assert select(specs, []) == specs
    with pytest.raises(ValueError, match="matches no study run"):
        select(specs, ["no-such-group"])
    lines = pending_report(tmp_path, ["alpha"]).splitlines()
    assert lines[0].startswith(f"{len(alpha)} of {len(alpha)} ")
    assert [line.split()[-1] for line in lines[1:]] == [s.run_name for s in alpha]


def test_only_is_refused_outside_the_study_and_when_it_matches_nothing(tmp_path):
    for argv, message in ((["--only", "alpha"], "--only selects runs of --preset study"),
                          (["--pending", "--only", "nope"], "matches no study run"),
                          (["--preset", "study", "--only", "nope"], "matches no study run")):
        argv = ["reproduce", "gridworld", "--out", str(tmp_path), *argv]
        args = build_parser(argv).parse_args(argv)
        with pytest.raises(SystemExit, match=message):
            args.func(args)
    assert not any(tmp_path.iterdir())  # refused before any worker started


@pytest.mark.parametrize("goal", [(4.0, 8.0), (2.0, 4.0)])
def test_the_optimal_policy_scores_100_for_any_goal(goal):
    params = GridWorldParams(goal=goal)
    starts = sample_starts(np.random.default_rng(5), 20_000, params)
    returns = undiscounted_return(lambda s: optimal_actions(s, params), starts, params)
    assert normalized_score(returns, params).mean() == pytest.approx(100.0, abs=0.5)
    # the reference above is computed with the same optimal_actions: check them apart, by a plain greedy loop
    # (a policy that ignored the goal would pass the score but not this)
    s, ret, g = starts[:200].copy(), np.zeros(200), np.array(goal)
    for _ in range(params.horizon):
        ret += np.exp(-0.5 * ((s - g) ** 2).sum(1))
        s = s + np.clip(g - s, -1, 1)
    np.testing.assert_allclose(returns[:200], ret, rtol=1e-6)
    np.testing.assert_allclose(s, np.broadcast_to(g, s.shape))


def test_pending_estimates_the_time_left_from_like_archived_runs(tmp_path):
    """--pending's last line: epochs left x the median seconds per epoch of archived runs like each (the
    cumulative wall_s restarts at a resume: the drop is not an epoch); runs with no like run are named."""
    from agents.study_runner import estimate_line

    spec = GridRunSpec(agent="sac", k=5, epochs=40)
    like = tmp_path / "archive" / replace(spec, seed=7).run_name
    like.mkdir(parents=True)
    (like / "spec.json").write_text(json.dumps(asdict(replace(spec, seed=7))))
    wall = [36.0 * e for e in range(1, 6)] + [36.0, 72.0, 108.0]  # resumed after epoch 5
    (like / "metrics.csv").write_text("epoch,wall_s\n" + "".join(f"{e},{w}\n" for e, w in enumerate(wall, 1)))
    line = estimate_line({spec: 100}, tmp_path / "archive")
    assert line.startswith("(estimated 1.0 h of one-core work, at least 1.0 h with 2 workers")  # one run: one core
    assert "not counted" not in line
    halves = estimate_line({spec: 50, replace(spec, seed=8): 50}, tmp_path / "archive")
    assert halves.startswith("(estimated 1.0 h of one-core work, at least 0.5 h with 2 workers")
    assert estimate_line({spec: 0}, tmp_path / "archive").startswith("(no epochs left")
    other = GridRunSpec(agent="ravl", k=10, num_critics=7, eta=1.0, hidden=256, epochs=50)
    assert "1 run(s) with no like archived run not counted" in estimate_line({spec: 100, other: 50},
                                                                            tmp_path / "archive")
    assert estimate_line({other: 50}, tmp_path / "archive").startswith("(no time estimate")


def test_pending_estimates_only_from_runs_made_with_the_same_threads(tmp_path):
    """An archived run's epochs count for the thread count its spec.json records (none recorded: one
    thread, the only setting before there was a record); a run resumed with another count counts for none."""
    from agents.study_runner import estimate_line, run_threads

    assert run_threads({}) == 1
    assert run_threads({"device": "cpu", "threads": 2}) == 2
    assert run_threads({"computed_with": [{"device": "cpu", "threads": 1}, {"device": "cpu", "threads": 2}]}) is None
    assert run_threads({"computed_with": [{"device": "cuda", "threads": 1}]}) is None
    spec = GridRunSpec(agent="sac", k=5, epochs=40)
    like = tmp_path / "archive" / replace(spec, seed=7).run_name
    like.mkdir(parents=True)
    (like / "spec.json").write_text(json.dumps({**asdict(replace(spec, seed=7)), "device": "cpu", "threads": 2}))
    (like / "metrics.csv").write_text("epoch,wall_s\n" + "".join(f"{e},{18.0 * e}\n" for e in range(1, 6)))
    assert estimate_line({spec: 100}, tmp_path / "archive").startswith("(no time estimate: no archived run")
    two = estimate_line({spec: 100, replace(spec, seed=8): 100}, tmp_path / "archive", threads=2, jobs=1)
    assert two.startswith("(estimated 1.0 h of work one run after another at 2 threads, at least 1.0 h with 1 worker")



def test_reproduce_seeds_is_a_count_and_a_list_of_seeds_is_refused_by_name(capsys):
    from eor_envs.cli import build_parser, main

    argv = ["reproduce", "gridworld", "--seeds", "2"]
    assert build_parser(argv).parse_args(argv).seeds == 2  # seeds 0 and 1
    with pytest.raises(SystemExit) as info:  # as `eor train --seeds 1 2` would mean: refused, not "unrecognized"
        main(["reproduce", "gridworld", "--seeds", "1", "2"])
    assert info.value.code == 2 and "--seeds is a count here: N seeds per agent" in capsys.readouterr().err
