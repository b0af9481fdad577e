"""The README's findings counted over runs: rules pick the right runs, claims are judged, a broken or
unbacked claim says so, and the README's table and claims hold over the archive."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from agents.study_docs import blocks, refresh
from agents.study_findings import FINDINGS, Finding, finding_counts, findings_table
from eor_envs.cli import main

from .test_reproduce import _write_run

REPO = Path(__file__).resolve().parents[2]
ARCHIVE = REPO / "results" / "gridworld"


def _rows(table: str) -> dict[str, list[str]]:
    return {cells[0]: cells for line in table.splitlines() if line.startswith("| ") and not line.startswith("| row")
            for cells in [[c.strip() for c in line.strip("|").split("|")]]}


def test_rules_pool_seeds_across_settings_and_judge_each_claim(tmp_path):
    # RAVL eta = 1: seed 0 learns, seed 1 parks; RAVL eta = 0.3 at N = 6 parks; SAC collapses (not RAVL)
    _write_run(tmp_path, "r1_s0", 0, [10, 99], [50, 90], [-20, -5])
    _write_run(tmp_path, "r1_s1", 1, [0, 0], [5, 6], [1, 1])
    _write_run(tmp_path, "r6", 0, [0, 0], [5, 6], [1, 1], num_critics=6, eta=0.3)
    _write_run(tmp_path, "sac", 0, [0, 0], [50, 500], [40, 400], agent="sac", num_critics=2, eta=0.0)
    ravl = lambda s: s.agent == "ravl"  # noqa: E731
    findings = (Finding("x", "RAVL never learns", ravl, "learned", "none"),
                Finding("y", "RAVL always bounded", ravl, "bounded", "all"),
                Finding("z", "SAC always overestimates", lambda s: s.agent == "sac", "overestimating", "all"),
                Finding("w", "no such runs", lambda s: s.k == 7, "learned", "count", (0, 0)),
                Finding("v", "RAVL learned in 1 of 3", ravl, "learned", "count", (1, 3)),
                Finding("u", "RAVL learned in 2 of 3", ravl, "learned", "count", (2, 3)))
    counts = {c["finding"].key: c for c in finding_counts(tmp_path, findings)}
    assert (counts["x"]["settings"], counts["x"]["n"], counts["x"]["learned"]) == (2, 3, 1)
    assert not counts["x"]["holds"]  # seed 0 learned: the claim is broken
    assert counts["y"]["holds"] and counts["y"]["bounded"] == 3
    assert counts["z"]["holds"] and (counts["z"]["n"], counts["z"]["overestimating"]) == (1, 1)
    assert counts["w"]["n"] == 0 and not counts["w"]["holds"]  # a claim over no runs is not backed
    assert counts["v"]["holds"] and not counts["u"]["holds"]  # a quoted count must equal the archive's
    rows = _rows(findings_table(tmp_path, findings))
    assert rows["x"][-2:] == ["learned in no seed", "**no**"] and rows["y"][-1] == "yes"
    assert rows["w"][-2:] == ["learned in 0 of 0 seeds", "**no**"]
    assert rows["v"][-2:] == ["learned in 1 of 3 seeds", "yes"] and rows["u"][-1] == "**no**"
    assert rows["x"][2:8] == ["2", "3", "1", "3", "0", "1"]  # settings, seeds, learned, bounded, over, both


def test_corl_runs_are_counted_only_by_corl_rows(tmp_path):
    _write_run(tmp_path, "ours", 0, [0, 0], [5, 6], [1, 1])
    _write_run(tmp_path, "corl", 0, [10, 99], [50, 90], [-20, -5], corl=True)  # learns
    ravl = lambda s: s.agent == "ravl"  # noqa: E731
    findings = (Finding("x", "RAVL never learns", ravl, "learned", "none"),
                Finding("y", "RAVL learns", ravl, "learned", "all", corl=True))
    counts = {c["finding"].key: c for c in finding_counts(tmp_path, findings)}
    assert counts["x"]["n"] == 1 and counts["x"]["holds"] and counts["y"]["n"] == 1 and counts["y"]["holds"]
    assert _rows(findings_table(tmp_path, findings))["y"][1] == "RAVL learns [CORL]"


def test_a_finding_with_an_unknown_verdict_or_claim_or_a_bad_quote_is_refused():
    with pytest.raises(ValueError, match="finding q: verdict must be one of"):
        Finding("q", "x", lambda s: True, "diverged", "all")
    with pytest.raises(ValueError, match="claim one of"):
        Finding("q", "x", lambda s: True, "learned", "most")
    with pytest.raises(ValueError, match="a count claim, and only one, carries quoted"):
        Finding("q", "x", lambda s: True, "learned", "count")
    with pytest.raises(ValueError, match="a count claim, and only one, carries quoted"):
        Finding("q", "x", lambda s: True, "learned", "all", (1, 2))
    with pytest.raises(ValueError, match=r"quoted must be \(k, n\) with 0 <= k <= n"):
        Finding("q", "x", lambda s: True, "learned", "count", (3, 2))


def test_the_cli_prints_the_findings_table(tmp_path, capsys):
    _write_run(tmp_path, "sac", 0, [0, 0], [50, 500], [40, 400], agent="sac", num_critics=2, eta=0.0)
    main(["reproduce", "gridworld", "--verdicts", "--findings", "--out", str(tmp_path)])
    assert capsys.readouterr().out.strip() == findings_table(tmp_path).strip()
    assert main(["reproduce", "gridworld", "--findings", "--out", str(tmp_path)]) == 2
    assert re.search("--findings go with --verdicts", capsys.readouterr().err)


def test_every_readme_claim_holds_over_the_archive_and_its_table_is_current():
    """A newly archived run that breaks a README claim fails here: change the README's words (and the rule in
    agents/study_findings.py) with the data. A stale table: run `make study-docs`."""
    broken = [f"{c['finding'].key}: {c['finding'].runs} ({c[c['finding'].verdict]} of {c['n']} "
              f"{c['finding'].verdict})" for c in finding_counts(ARCHIVE) if not c["holds"]]
    assert not broken, f"README claims no longer backed by results/gridworld: {broken}"
    readme = REPO / "README.md"
    sources = [s for s, _, _ in blocks(readme.read_text())]
    assert sources == ["--verdicts --findings", "eor train --summarize --findings"]
    assert refresh(readme, ARCHIVE, check=True) == ([], 0), "run `make study-docs` after archiving runs"
    assert len(FINDINGS) == len({f.key for f in FINDINGS})


def test_every_readme_mujoco_claim_holds_over_the_offline_archive():
    """The README's MuJoCo findings (agents/offline_findings.py) over results/offline: a newly archived run that
    breaks one fails here; change the README's words with the data."""
    from agents.offline_findings import finding_counts

    broken = [f"{c['finding'].key}: {c['finding'].runs} ({c['passed']} of {c['n']})"
              for c in finding_counts() if not c["holds"]]
    assert not broken, f"README MuJoCo claims no longer backed by results/offline: {broken}"


@pytest.mark.parametrize("ravl_archive, archive, epochs, seeds", [
    ("results/offline_20", "results/offline_20", 20, 3), ("results/offline", "results/offline", 60, 3),
    ("results/offline_70", "results/offline", 70, 2)])
def test_ravl_has_the_smallest_error_and_mean_q_of_its_archive(ravl_archive, archive, epochs, seeds):
    """README and docs/offline.md: RAVL's seeds overestimate least at the data of every model-based run of the
    archive (20 epochs; at 60 RAVL's runs in results/offline end, the 2-critic Oracle, MOPO and MBPO runs there train
    to 70, RAVL's own 70-epoch runs are in results/offline_70), and their mean Q at RAVL's last epoch is below every
    2-critic run's at that same epoch."""
    from agents.offline_archive import archived_runs

    ravl = [r for r in archived_runs(REPO / ravl_archive) if r["spec"]["algo"] == "ravl"]
    others = [r for r in archived_runs(REPO / archive) if r["spec"]["algo"] not in ("bc", "ravl")]
    assert len(ravl) >= seeds and len(others) >= 9

    def q_at(run, epoch):
        (at,) = np.flatnonzero(run["metrics"]["epoch"] == epoch)
        return run["metrics"]["q_mean"][at]

    assert {r["spec"]["epochs"] for r in ravl} == {epochs}
    assert max(r["probe"]["q_error_mean"] for r in ravl) < min(r["probe"]["q_error_mean"] for r in others)
    assert max(q_at(r, epochs) for r in ravl) < min(q_at(r, epochs) for r in others)


def test_the_table_counts_the_study_runs_archived(tmp_path):
    """The line under the table: finished study runs (history.pt and every epoch) of the study's list."""
    from agents.gridworld_study import study_specs
    from agents.study_findings import study_progress

    specs = [spec for _, spec in study_specs()]
    _write_run(tmp_path, "r1_s0", 0, [0, 0], [5, 6], [1, 1])  # not a study run's name: counted by no line
    done = tmp_path / specs[0].run_name
    done.mkdir()
    (done / "history.pt").write_bytes(b"")
    (done / "metrics.csv").write_text("epoch\n" + "".join(f"{e}\n" for e in range(1, specs[0].epochs + 1)))
    part = tmp_path / specs[1].run_name  # one epoch short of its spec: not finished
    part.mkdir()
    (part / "history.pt").write_bytes(b"")
    (part / "metrics.csv").write_text("epoch\n" + "".join(f"{e}\n" for e in range(1, specs[1].epochs)))
    assert study_progress(tmp_path) == (1, len(specs))
    assert (f"The archive holds 1 of the {len(specs)} runs of `--preset study`; the other {len(specs) - 1} are "
            "listed by") in findings_table(tmp_path, FINDINGS[:1])


def test_the_leaderboard_submissions_agree_with_the_offline_archive():
    """Each archived MuJoCo run's 100 evaluation returns are those its leaderboard submission records (the
    submissions came first; the archive reran them): the two records of one run cannot drift apart."""
    from agents.submission_checks import offline_submission_checks

    compared, problems = offline_submission_checks(REPO / "results/offline", REPO / "leaderboard/submissions")
    assert not problems
    assert compared >= 15  # Oracle, MOPO, MBPO, RAVL and BC: seeds 0-2 each
    # the 20-epoch runs, kept apart: their names are the 70-epoch runs' (a run's name has no epoch count)
    compared, problems = offline_submission_checks(REPO / "results/offline_20", REPO / "leaderboard/submissions")
    assert not problems and compared >= 12  # Oracle, MOPO, MBPO, RAVL: seeds 0-2 each
    compared, problems = offline_submission_checks(REPO / "results/offline_50", REPO / "leaderboard/submissions")
    assert not problems and compared >= 3  # MBPO's 50-epoch seeds 0-2
    compared, problems = offline_submission_checks(REPO / "results/offline_70", REPO / "leaderboard/submissions")
    assert not problems and compared >= 2  # RAVL's 70-epoch seeds


def test_the_grid_world_submissions_are_reproduced_by_the_archive():
    """Every seed of every grid-world submission: the archived run submission_sources.json names for it has its
    settings, and its policy.pt gives its 100 returns again."""
    from agents.submission_checks import gridworld_submission_checks

    compared, problems = gridworld_submission_checks(REPO / "results/gridworld", REPO / "leaderboard/submissions")
    assert not problems, "\n".join(problems)
    assert compared >= 90  # 21 submissions; two of them hold 20 seeds
