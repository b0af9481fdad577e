"""agents.submission_checks on tiny grid-world runs: each seed of a submission names its run in
submission_sources.json; a run whose spec contradicts the submission, or whose policy does not give the seed's returns
again, and a submission with no runs named are reported (the repository's archive: test_study_findings.py)."""

from __future__ import annotations

import json
import shutil

import pytest

from agents.submission_checks import _stated, gridworld_submission_checks
from eor_envs.cli import main
from eor_envs.evaluation import evaluate
from eor_envs.leaderboard import file_name, make_submission

RUN = "sac_k5_N2_eta0_w64_r32_G2_s{}"


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("gw")
    assert main(["reproduce", "gridworld", "--epochs", "1", "--rollouts", "32", "--updates", "2", "--jobs", "1",
                 "--agents", "sac", "--seeds", "2", "--out", str(out)]) == 0
    return out


@pytest.fixture()
def archive(tiny_runs, tmp_path):
    """A copy of the tiny runs that a test gives its own submission_sources.json."""
    dst = tmp_path / "archive"
    shutil.copytree(tiny_runs, dst)
    return dst


def _submit(subs, algorithm: str, result: dict) -> str:
    sub = make_submission([result], algorithm, "gridworld", "git:test", 2, 32, "true", "CPU", date="2026-12-21")
    subs.mkdir(exist_ok=True)
    (subs / file_name(sub)).write_text(json.dumps(sub))
    return file_name(sub)


def _sources(archive, mapping: dict) -> None:
    (archive / "submission_sources.json").write_text(json.dumps(mapping))


def test_each_seed_is_checked_against_the_run_it_names(archive, tmp_path):
    policies = [str(archive / RUN.format(s) / "policy.pt") for s in (0, 1)]
    result = evaluate(policies, "eor/GridWorld-v0", episodes=5, seeds=[0, 1]).to_dict()
    subs = tmp_path / "subs"
    name = _submit(subs, "SAC [k=5]", result)
    _sources(archive, {name: [RUN.format(0), RUN.format(1)]})
    assert gridworld_submission_checks(archive, subs) == (2, [])
    _sources(archive, {name: [RUN.format(0), RUN.format(0)]})  # seed 1 names seed 0's run
    assert gridworld_submission_checks(archive, subs)[1] == [
        f"{name} seed 1: {RUN.format(0)} cannot be its run: its seed is 0, not 1"]
    _sources(archive, {name: [RUN.format(0), RUN.format(1)]})
    result["returns"][1][3] += 0.5  # seed 1's fourth episode, as no run gives it
    ref = result["reference_scores"]
    result["normalized_scores"] = [[100 * (r - ref[0]) / (ref[1] - ref[0]) for r in row] for row in result["returns"]]
    _submit(subs, "SAC [k=5]", result)
    assert gridworld_submission_checks(archive, subs) == (2, [
        f"{name} seed 1: {RUN.format(1)}'s policy.pt does not give its returns again (up to 0.5 apart)"])


@pytest.mark.parametrize("algorithm, why", [
    ("SAC [k=10]", "its k is 5, not 10"),
    ("SAC [k=5, retain 50]", "its buffer_retain_epochs is 5, not 50"),  # what the name leaves unsaid counts too:
    ("SAC [k=5, alpha 0.1 fixed]", "its alpha is None, not 0.1"),  # a run with other settings cannot stand in
    ("RAVL (N=3, eta=1) [k=5]", "its agent is 'sac', not 'ravl'"),
])
def test_a_run_whose_spec_contradicts_the_name_is_refused(archive, tmp_path, algorithm, why):
    result = evaluate(str(archive / RUN.format(0) / "policy.pt"), "eor/GridWorld-v0", episodes=3).to_dict()
    name = _submit(tmp_path / "subs", algorithm, result)
    _sources(archive, {name: [RUN.format(0)]})
    assert gridworld_submission_checks(archive, tmp_path / "subs") == (1, [
        f"{name} seed 0: {RUN.format(0)} cannot be its run: {why}"])


def test_runs_not_named_or_named_wrongly_are_reported(archive, tmp_path):
    result = evaluate(str(archive / RUN.format(0) / "policy.pt"), "eor/GridWorld-v0", episodes=3).to_dict()
    subs = tmp_path / "subs"
    name = _submit(subs, "SAC [k=5]", result)
    sources = archive / "submission_sources.json"
    assert gridworld_submission_checks(archive, subs) == (0, [
        f"{name}: {sources} must list one run per seed [0], got None"])
    _sources(archive, {name: ["../" + RUN.format(0)], "gridworld__mu0__gone.json": ["x"]})
    assert gridworld_submission_checks(archive, subs) == (1, [
        f"{name} seed 0: '../{RUN.format(0)}' is not the name of a run directory in {archive}",
        f"{sources} names gridworld__mu0__gone.json, which is not a grid-world submission"])
    _sources(archive, {name: ["no_such_run"]})
    assert gridworld_submission_checks(archive, subs)[1] == [
        f"{name} seed 0: {archive / 'no_such_run'} holds no archived run (spec.json and policy.pt)"]


@pytest.mark.parametrize("algorithm, stated", [
    ("RAVL (N=3, eta=1) [k=5]", {"num_critics": 3, "eta": 1.0, "k": 5}),
    ("SAC-N (N=10) [k=10, retain 50]", {"num_critics": 10, "eta": 0.0, "k": 10, "buffer_retain_epochs": 50}),
    ("SAC-OraclePatch [k=10, w256, paper preset]", {"num_critics": 2, "k": 10, "hidden": 256}),
    ("SAC-N (N=10) [k=10, alpha 0.1 fixed]", {"num_critics": 10, "eta": 0.0, "k": 10, "alpha": 0.1}),
    ("RAVL (N=3, eta=0.01) [k=10]", {"num_critics": 3, "eta": 0.01, "k": 10}),
])
def test_the_settings_a_name_states(algorithm, stated):
    assert _stated(algorithm) == stated
