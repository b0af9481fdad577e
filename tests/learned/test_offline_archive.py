"""`eor train --archive` / `--summarize`: finished runs are kept with their final probe and evaluation, unfinished or
damaged ones are refused before anything is written, and the archived networks answer `--probe` as the checkpoint."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.offline import OfflineSpec, train_offline
from agents.offline_archive import archive_offline, offline_table
from agents.offline_probe import probe_run
from eor_envs.evaluation import evaluate

from .conftest import DATASET_ID

TINY = {"epochs": 2, "updates_per_epoch": 5, "eval_every": 1, "eval_episodes": 2, "hidden": 32,
        "probe_starts": 4, "probe_horizon": 10}


@pytest.fixture
def runs(dataset, tmp_path):
    """A finished oracle run (model-based: buffer probe too) and a finished BC run (no critic)."""
    oracle = train_offline(OfflineSpec("oracle", DATASET_ID, num_rollouts=16, **TINY), tmp_path / "runs")
    bc = train_offline(OfflineSpec("bc", DATASET_ID, **TINY), tmp_path / "runs")
    return oracle, bc


def test_a_finished_run_is_archived_with_its_final_probe_and_evaluation(runs, tmp_path):
    oracle, bc = runs
    dst = tmp_path / "archive"
    assert archive_offline([oracle, bc], dst, probe_starts=4, episodes=3) == [dst / oracle.name, dst / bc.name]
    assert sorted(p.name for p in (dst / oracle.name).iterdir()) == [
        "critics.pt", "evaluation.json", "metrics.csv", "policy.pt", "probe.json", "spec.json"]
    assert sorted(p.name for p in (dst / bc.name).iterdir()) == ["evaluation.json", "metrics.csv", "policy.pt",
                                                                "spec.json"]
    assert (dst / oracle.name / "metrics.csv").read_bytes() == (oracle / "metrics.csv").read_bytes()
    probe = json.loads((dst / oracle.name / "probe.json").read_text())
    assert probe == json.loads(json.dumps(probe_run(oracle, starts=4)))  # the checkpoint's, buffer columns too
    assert probe["epoch"] == 2 and np.isfinite(probe["q_err_edge"])
    ev = json.loads((dst / bc.name / "evaluation.json").read_text())
    want = evaluate(str(bc / "policy.pt"), dataset_id=DATASET_ID, episodes=3, seeds=(0,))
    assert ev["episodes"] == 3 and ev["seeds"] == [0] and ev["returns"] == want.to_dict()["returns"]


def test_the_archived_networks_answer_probe_as_the_checkpoint_did(runs, tmp_path):
    oracle, _ = runs
    (archived,) = archive_offline([oracle], tmp_path / "archive", probe_starts=4, episodes=2)
    here, there = probe_run(oracle, starts=4, horizon=30), probe_run(archived, starts=4, horizon=30)
    assert "q_err_edge" in here and "q_err_edge" not in there  # the buffer stayed behind
    same = ("epoch", "q_estimate_mean", "true_value_mean", "q_estimate_k_mean", "true_value_k_mean", "alpha")
    assert {k: there[k] for k in same} == pytest.approx({k: here[k] for k in same})


def test_an_unfinished_or_damaged_run_is_refused_and_nothing_is_written(runs, tmp_path):
    oracle, bc = runs
    dst = tmp_path / "archive"
    spec = json.loads((oracle / "spec.json").read_text())
    (oracle / "spec.json").write_text(json.dumps({**spec, "epochs": 3}))
    with pytest.raises(ValueError, match="trained 2 of its 3 epochs"):
        archive_offline([bc, oracle], dst, probe_starts=4, episodes=2)
    assert not dst.exists()  # bc passed, but nothing is written until every run has
    (oracle / "spec.json").write_text(json.dumps(spec))
    (oracle / "critics.pt").write_bytes(b"not torch")
    with pytest.raises(ValueError, match="critics.pt is damaged"):
        archive_offline([oracle], dst, probe_starts=4, episodes=2)
    with pytest.raises(FileNotFoundError, match="no spec.json"):
        archive_offline([tmp_path / "nothing"], dst)
    assert not dst.exists()


def test_rearchiving_keeps_the_probe_and_a_changed_request_needs_the_checkpoint(runs, tmp_path):
    oracle, _ = runs
    (archived,) = archive_offline([oracle], tmp_path / "archive", probe_starts=4, episodes=2)
    before = {p.name: p.read_bytes() for p in archived.iterdir()}
    assert archive_offline([archived], tmp_path / "archive", probe_starts=4, episodes=2) == [archived]
    assert {p.name: p.read_bytes() for p in archived.iterdir()} == before
    with pytest.raises(ValueError, match="no checkpoint.pt to probe its last epoch with 8 starts"):
        archive_offline([archived], tmp_path / "archive", probe_starts=8, episodes=2)


def test_the_table_and_the_cli(runs, tmp_path, capsys):
    from eor_envs.cli import main

    oracle, bc = runs
    dst = tmp_path / "archive"
    assert main(["train", "--archive", str(oracle), str(bc), "--archive-dir", str(dst), "--probe-starts", "4",
                 "--eval-episodes", "2"]) == 0
    assert f"archived {dst / oracle.name}" in capsys.readouterr().out
    table = offline_table(dst)
    lines = table.splitlines()
    assert len(lines) == 4 and lines[2].startswith(f"| {bc.name} | 2 | ") and "| - | - |" in lines[2]
    probe = json.loads((dst / oracle.name / "probe.json").read_text())
    assert f"| {probe['q_estimate_mean']:,.1f} | {probe['true_value_mean']:.1f} |" in lines[3]
    assert "(2 ep.)" in lines[3] and "highest" in lines[3]
    assert main(["train", "--summarize", "--archive-dir", str(dst)]) == 0
    assert capsys.readouterr().out == table
    from agents.study_docs import render
    assert render(f"eor train --summarize --archive-dir {dst}", tmp_path) == table  # docs/offline.md's block
    assert main(["train", "--summarize", "--archive-dir", str(tmp_path / "none")]) == 2
    assert "no archive at" in capsys.readouterr().err
    assert main(["train", "--archive", str(oracle), "--probe", str(oracle)]) == 2
    assert "separate commands" in capsys.readouterr().err
    assert main(["train", "--archive", str(tmp_path / "nothing"), "--archive-dir", str(dst)]) == 2
    assert "--archive: " in capsys.readouterr().err


def test_findings_count_the_archived_runs_and_a_claim_needs_a_run(runs, tmp_path, capsys):
    from agents.offline_findings import FINDINGS, finding_counts, findings_table, pooled_probes
    from eor_envs.cli import main

    oracle, bc = runs
    dst = tmp_path / "archive"
    archive_offline([oracle, bc], dst, probe_starts=4, episodes=2)
    probe = json.loads((dst / oracle.name / "probe.json").read_text())
    counts = {c["finding"].key: c for c in finding_counts(dst)}
    assert set(counts) == {f.key for f in FINDINGS}
    # the fixture archives an Oracle run and a BC run: no MOPO or MBPO run for M1a and M1b
    assert {k: c["n"] for k, c in counts.items()} == {k: 0 if k in ("M1a", "M1b") else 1 for k in counts}
    want = probe["q_err_edge"] > probe["q_err_other"]
    assert counts["M3"]["passed"] == int(want) and counts["M3"]["holds"] == want
    from agents.gridworld_plots import read_metrics
    m = read_metrics(dst / oracle.name)
    edge, other = np.asarray(m["q_err_edge"]), np.asarray(m["q_err_other"])
    assert np.isfinite(edge).sum() == 2  # a probe at each of the 2 epochs (eval_every 1)
    assert counts["M3t"]["passed"] == int((edge > other).sum() == 2)  # "most" of 2 probes is both
    pool = pooled_probes(dst)  # the README's pooled line under the table: the same probes, counted once more
    assert (pool["runs"], pool["probes"], pool["error_higher"]) == (1, 2, int((edge > other).sum()))
    over = (edge > 0) & (other > 0)
    assert pool["both_over"] == over.sum() and (not over.any() or pool["median_gap"] == pytest.approx(
        np.median(edge[over] / other[over] - 1)))
    assert f"Pooled over the 1 run's 2 probes over training: the error is larger at the edge-of-reach next states at " \
           f"{pool['error_higher']} " in findings_table(dst)
    bc_score = json.loads((dst / bc.name / "evaluation.json").read_text())["normalized_scores"][0]
    oracle_score = json.loads((dst / oracle.name / "evaluation.json").read_text())["normalized_scores"][0]
    assert counts["M5"]["holds"] == (np.mean(oracle_score) < np.mean(bc_score))
    (dst / oracle.name / "evaluation.json").unlink()  # no longer an archived run: nothing behind the claims
    assert not any(c["holds"] for c in finding_counts(dst)) and "| 0 of 0 | **no** |" in findings_table(dst)
    assert main(["train", "--summarize", "--findings", "--archive-dir", str(dst)]) == 0
    assert capsys.readouterr().out == findings_table(dst)


def test_the_leaderboard_is_checked_against_the_archived_evaluations(runs, tmp_path):
    from agents.submission_checks import offline_submission_checks as submission_checks
    from eor_envs.cli import main

    oracle, _ = runs
    dst, subs = tmp_path / "archive", tmp_path / "subs"
    (archived,) = archive_offline([oracle], dst, probe_starts=4, episodes=2)
    subs.mkdir()
    assert main(["submit", "--results", str(archived / "evaluation.json"), "--algorithm", "Oracle (tiny)",
                 "--track", "mujoco-oracle", "--code-version", "git:test", "--gradient-steps", "10",
                 "--rollouts-collected", "32", "--dynamics", "true", "--hardware", "CPU",
                 "--submissions-dir", str(subs)]) == 0
    assert submission_checks(dst, subs) == (1, [])  # 2 epochs x 5 updates, seed 0: the same returns
    ev = json.loads((archived / "evaluation.json").read_text())
    ev["returns"][0][1] += 1e-3
    (archived / "evaluation.json").write_text(json.dumps(ev))
    compared, problems = submission_checks(dst, subs)
    assert compared == 1 and problems == [f"{oracle.name}: its evaluation.json's returns differ from seed 0's in "
                                          f"the submission 'Oracle (tiny)' ({DATASET_ID})"]
    spec = json.loads((archived / "spec.json").read_text())
    (archived / "spec.json").write_text(json.dumps({**spec, "epochs": 3}))  # another budget: not that submission's
    assert submission_checks(dst, subs) == (0, [])


def test_the_archive_is_written_under_the_lock_the_grid_archiver_takes(runs, tmp_path, monkeypatch):
    import contextlib

    import agents.offline_archive as archive_module
    from eor_envs import atomic

    oracle, bc = runs
    events = []

    @contextlib.contextmanager
    def spy_lock(directory):
        with atomic.directory_lock(directory):
            events.append(("lock", directory))
            yield
            events.append(("unlock", directory))

    def spy_replace(target, files):
        events.append(("write", target.name))
        atomic.atomic_replace_dir(target, files)

    monkeypatch.setattr(archive_module, "directory_lock", spy_lock)
    monkeypatch.setattr(archive_module, "atomic_replace_dir", spy_replace)
    dst = tmp_path / "archive"
    archive_offline([oracle, bc], dst, probe_starts=4, episodes=2)
    assert events == [("lock", dst), ("write", oracle.name), ("write", bc.name), ("unlock", dst)]
    assert (dst / atomic.LOCK_NAME).is_file()
