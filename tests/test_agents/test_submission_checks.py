"""agents.submission_checks on a tiny grid-world run: the run behind a submission is found by its returns, and a
seed that no run gives again is named (the repository's own archive is checked in test_study_findings.py)."""

from __future__ import annotations

import json

import pytest

from agents.submission_checks import _stated, gridworld_submission_checks
from eor_envs.cli import main
from eor_envs.evaluation import evaluate
from eor_envs.leaderboard import file_name, make_submission


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("gw")
    assert main(["reproduce", "gridworld", "--epochs", "1", "--rollouts", "32", "--updates", "2", "--jobs", "1",
                 "--agents", "sac", "--seeds", "2", "--out", str(out)]) == 0
    return out


def _submit(subs, algorithm: str, result: dict) -> None:
    sub = make_submission([result], algorithm, "gridworld", "git:test", 2, 32, "true", "CPU", date="2026-12-21")
    subs.mkdir(exist_ok=True)
    (subs / file_name(sub)).write_text(json.dumps(sub))


def test_each_seed_is_matched_to_the_run_that_gives_its_returns(tiny_runs, tmp_path):
    policies = [str(tiny_runs / f"sac_k5_N2_eta0_w64_r32_G2_s{s}" / "policy.pt") for s in (0, 1)]
    result = evaluate(policies, "eor/GridWorld-v0", episodes=5, seeds=[0, 1]).to_dict()
    subs = tmp_path / "subs"
    _submit(subs, "SAC [k=5]", result)
    assert gridworld_submission_checks(tiny_runs, subs) == (2, [])
    result["returns"][1][3] += 0.5  # seed 1's fourth episode, as no run gives it
    ref = result["reference_scores"]
    result["normalized_scores"] = [[100 * (r - ref[0]) / (ref[1] - ref[0]) for r in row] for row in result["returns"]]
    _submit(subs, "SAC [k=5]", result)
    compared, problems = gridworld_submission_checks(tiny_runs, subs)
    assert compared == 2 and problems == [
        "'SAC [k=5]' seed 1: no archived run of 1 with its agent, seed, budget and stated settings reproduces its "
        "returns (closest: sac_k5_N2_eta0_w64_r32_G2_s1, returns up to 0.5 apart)"]


def test_a_submission_whose_stated_settings_no_run_has_is_named(tiny_runs, tmp_path):
    policy = str(tiny_runs / "sac_k5_N2_eta0_w64_r32_G2_s0" / "policy.pt")
    _submit(tmp_path / "subs", "SAC [k=10]", evaluate(policy, "eor/GridWorld-v0", episodes=3).to_dict())
    compared, problems = gridworld_submission_checks(tiny_runs, tmp_path / "subs")
    assert compared == 1 and problems == ["'SAC [k=10]' seed 0: no archived run of 0 with its agent, seed, budget and "
                                          "stated settings reproduces its returns"]


@pytest.mark.parametrize("algorithm, stated", [
    ("RAVL (N=3, eta=1) [k=5]", {"num_critics": 3, "eta": 1.0, "k": 5}),
    ("SAC-N (N=10) [k=10, retain 50]", {"num_critics": 10, "eta": 0.0, "k": 10}),
    ("SAC-OraclePatch [k=10, w256, paper preset]", {"num_critics": 2, "k": 10}),
    ("RAVL (N=3, eta=0.01) [k=10]", {"num_critics": 3, "eta": 0.01, "k": 10}),
])
def test_the_settings_a_name_states(algorithm, stated):
    assert _stated(algorithm) == stated
