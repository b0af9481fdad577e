"""`eor reproduce gridworld` end to end on a tiny budget: every output is written."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from eor_envs.cli import main


@pytest.mark.slow  # ~20 s on a free core (three tiny runs, three figures); over a minute on a busy one
def test_reproduce_gridworld_tiny_writes_figures_and_table(tmp_path, capsys):
    out = tmp_path / "gw"
    rc = main(["reproduce", "gridworld", "--epochs", "1", "--rollouts", "32", "--updates", "2", "--jobs", "1",
               "--ravl-critics", "3", "--out", str(out)])
    assert rc == 0
    for name in ("figure2_k5.png", "figure3_k5.png", "figure4_k5.png", "results.md"):
        assert (out / name).is_file(), name
    text = (out / "results.md").read_text()
    assert "SAC [k=5]" in text and "SAC-OraclePatch [k=5]" in text and "RAVL (N=3, eta=1) [k=5]" in text
    assert "In short:" in capsys.readouterr().out
    assert main(["reproduce", "gridworld", "--summarize", "--out", str(out)]) == 0


def test_probe_reports_critic_and_true_values_of_a_run(tmp_path, capsys):
    from agents.gridworld import GridRunSpec, run_gridworld
    from agents.gridworld_probe import load_run_agent, probe, probe_report
    from agents.study_archive import archive_runs
    from eor_envs.gridworld.core import GridWorldParams

    spec = GridRunSpec(epochs=1, num_rollouts=32, updates_per_epoch=2, checkpoint_every=1, diag_every=1)
    run = run_gridworld(spec, tmp_path)
    agent, loaded, epoch = load_run_agent(run)
    assert epoch == 1 and loaded["agent"] == "sac"
    res = probe(agent, GridWorldParams())
    np.testing.assert_allclose(res["points"][-1], (4.0, 8.0))
    for name in ("policy", "toward goal", "stay"):
        assert np.isfinite(res[f"{name}/critic"]).all() and np.isfinite(res[f"{name}/true"]).all()
    # standing still at the goal: reward 1 now, then the policy's value from the goal
    assert res["stay/true"][-1] > 1.0
    assert main(["reproduce", "gridworld", "--probe", str(run)]) == 0
    assert "toward goal" in capsys.readouterr().out
    with pytest.raises(FileNotFoundError, match="spec.json"):
        load_run_agent(tmp_path)
    report = probe_report(run)
    archived = tmp_path / "archive"
    assert archive_runs(tmp_path, archived) == [run.name]
    assert not (archived / run.name / "checkpoint.pt").exists()
    # an archived run's critics.pt (final networks, no buffer) gives the checkpoint's report
    assert probe_report(archived / run.name) == report
    (archived / run.name / "critics.pt").write_bytes(b"not a torch file")
    assert main(["reproduce", "gridworld", "--probe", str(archived / run.name)]) == 2
    assert re.search("critics.pt", capsys.readouterr().err)
    (archived / run.name / "critics.pt").unlink()  # as a run archived before critics.pt: policy only
    assert main(["reproduce", "gridworld", "--probe", str(archived / run.name)]) == 2
    assert re.search("no checkpoint.pt or critics.pt", capsys.readouterr().err)


def test_plot_draws_figures_and_table_for_given_run_directories(tmp_path, capsys):
    from agents.gridworld import GridRunSpec, run_gridworld

    base = GridRunSpec(epochs=1, num_rollouts=32, updates_per_epoch=2, checkpoint_every=1, diag_every=1)
    runs = [run_gridworld(GridRunSpec(**{**base.__dict__, "seed": s}), tmp_path / "runs") for s in (0, 1)]
    figs = tmp_path / "figs"
    assert main(["reproduce", "gridworld", "--plot", *map(str, runs), "--figures", str(figs)]) == 0
    for name in ("figure2_k5.png", "figure3_k5.png", "figure4_k5.png", "results.md"):
        assert (figs / name).read_bytes(), name
    assert "| SAC [k=5] | 2 |" in (figs / "results.md").read_text()  # one row, over both seeds
    assert not list(figs.glob(".*"))  # no temp files left
    assert main(["reproduce", "gridworld", "--plot", str(tmp_path), "--figures", str(tmp_path / "x")]) == 2
    assert re.search("not a grid-world run directory", capsys.readouterr().err)
    # two settings under one agent label (width 64 and width 32 here) and a run at another goal: never pooled
    wide = run_gridworld(GridRunSpec(**{**base.__dict__, "hidden": 32}), tmp_path / "runs")
    goal = run_gridworld(GridRunSpec(**{**base.__dict__, "goal": (2.0, 4.0)}), tmp_path / "runs")
    mixed = tmp_path / "mixed"
    assert main(["reproduce", "gridworld", "--plot", *map(str, [*runs, wide, goal]), "--figures", str(mixed)]) == 0
    text = (mixed / "results.md").read_text()
    assert "| SAC [k=5] w64 r32 G2 E1 | 2 |" in text and "| SAC [k=5] w32 r32 G2 E1 | 1 |" in text
    assert "## k = 5 (eor/GridWorldRolloutK5-v0, goal (2, 4))" in text and (mixed / "figure2_k5_g2,4.png").exists()
    (runs[1] / "history.pt").unlink()  # as in a run that has not finished
    assert main(["reproduce", "gridworld", "--plot", str(runs[1]), "--figures", str(tmp_path / "x")]) == 2
    assert re.search("no history.pt", capsys.readouterr().err)
    assert not (tmp_path / "x").exists()


def test_gradient_coherence_is_one_for_identical_critics_and_zero_for_opposed_ones():
    import torch

    from agents.gridworld_probe import gradient_coherence
    from agents.sac import SAC, SACConfig

    agent = SAC(SACConfig(obs_dim=2, act_dim=2, num_critics=2, hidden=16), seed=3)
    obs = np.random.default_rng(0).uniform(-3, 3, (7, 2))
    act = np.random.default_rng(1).uniform(-1, 1, (7, 2))
    assert (gradient_coherence(agent, obs, act) < 0.999).any()  # independent initialisations disagree
    with torch.no_grad():
        for layer in agent.critic.net:
            if hasattr(layer, "weight"):
                layer.weight[1] = layer.weight[0]
                layer.bias[1] = layer.bias[0]
    np.testing.assert_allclose(gradient_coherence(agent, obs, act), 1.0, atol=1e-6)
    with torch.no_grad():  # Q_1 = -Q_0: every action-gradient exactly cancels its partner's
        agent.critic.net[-1].weight[1] *= -1
        agent.critic.net[-1].bias[1] *= -1
    np.testing.assert_allclose(gradient_coherence(agent, obs, act), 0.0, atol=1e-6)


def test_archive_keeps_what_summarize_and_evaluate_need_without_the_checkpoint(tmp_path, capsys):
    from agents.gridworld import GridRunSpec, run_gridworld
    from agents.gridworld_report import summarize

    runs, archive = tmp_path / "runs", tmp_path / "results"
    run = run_gridworld(GridRunSpec(epochs=1, num_rollouts=32, updates_per_epoch=2, diag_every=1), runs)
    (runs / "not-a-run").mkdir()  # ignored: no metrics.csv
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(archive)]) == 0
    assert "archived 1 run(s)" in capsys.readouterr().out
    kept = archive / run.name
    assert sorted(p.name for p in kept.iterdir()) == ["critics.pt", "history.pt", "metrics.csv", "policy.pt",
                                                      "spec.json"]  # not checkpoint.pt (the buffer)
    assert (kept / "metrics.csv").read_bytes() == (run / "metrics.csv").read_bytes()
    assert summarize(archive) == summarize(runs)

    # --only picks run directories by name pattern (or study group); a pattern matching nothing is refused
    import shutil
    shutil.copytree(run, runs / "other_run")
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(tmp_path / "two"),
                 "--only", "other_*"]) == 0
    assert sorted(p.name for p in (tmp_path / "two").iterdir() if not p.name.startswith(".")) == ["other_run"]
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(tmp_path / "two"),
                 "--only", "nothing_*"]) == 2
    assert "matches no run" in capsys.readouterr().err

    # the archive may not be --out itself (each run would lose its checkpoint), through any spelling of the path
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(runs / ".." / "runs")]) == 2
    assert "run directory" in capsys.readouterr().err and (run / "checkpoint.pt").is_file()
    # a damaged file stops the archive before any run is copied, naming the file
    (runs / "other_run" / "history.pt").write_bytes((run / "history.pt").read_bytes()[:100])
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(tmp_path / "three")]) == 2
    assert "other_run/history.pt is damaged" in capsys.readouterr().err
    assert not [p for p in (tmp_path / "three").glob("*") if not p.name.startswith(".")]
    (runs / "other_run" / "metrics.csv").write_text("epoch,q_mean\n1,2\n")
    assert main(["reproduce", "gridworld", "--out", str(runs), "--archive", str(tmp_path / "three")]) == 2
    assert "other_run/metrics.csv lacks the numeric column(s) score" in capsys.readouterr().err
    # the readers name the damaged file too (there are hundreds of run directories)
    for view in ("--summarize", "--verdicts"):
        assert main(["reproduce", "gridworld", view, "--out", str(runs)]) == 2
        assert "other_run/metrics.csv lacks" in capsys.readouterr().err
    (runs / "other_run" / "spec.json").write_text('{"agent": "sac",')
    assert main(["reproduce", "gridworld", "--summarize", "--out", str(runs)]) == 2
    assert "other_run/spec.json is not valid JSON" in capsys.readouterr().err


def _row(agent: str, score: float, q: float, err_edge: float, err_other: float, alpha: float = 1e-3) -> dict:
    a = np.array
    return {"agent": agent, "final_state": "(0, 0)", "_score": a([score]), "_q": a([q]), "_edge": a([0.04]),
            "_qerr_edge": a([err_edge]), "_qerr_other": a([err_other]), "_alpha": a([alpha]), "_entropy": a([1.36])}


def test_plain_words_judge_overestimation_against_the_true_values_not_only_the_bound():
    from agents.gridworld_report import plain_words

    # This AVX2 host's demo SAC: edge-seeking at mean Q 68 where every true value is ~0 (below the bound 100).
    text = plain_words([_row("SAC", -0.1, 68.4, 70.7, 68.8), _row("Patch", -0.1, 3.2, 13.4, 3.2),
                        _row("Big", 0.0, 202.0, 213.0, 204.0), _row("Good", 99.0, 90.0, -50.0, -5.9)])
    head = text.splitlines()[0]
    assert head.startswith("In short: SAC, Big overestimated")
    assert "Big went past the bound 100" in head and "Good learned the task" in head
    assert "+70.7 at edge-of-reach next states, +68.8 at the others" in text
    # over seeds: the head counts the seeds that learned or went past the bound, not the mean's verdict
    two = _row("Patch", 0.0, 0.0, 0.0, 0.0) | {"_score": np.array([8.4, 99.5]), "_q": np.array([46.5, 150.0])}
    text = plain_words([two])
    assert "Patch in 1 of 2 seeds learned the task" in text and "Patch in 1 of 2 seeds went past" in text
    assert "learned the task in 1 of 2 seeds; per seed 8.4, 99.5" in text
    # a fixed alpha = 0.1 critic sits ~11 above the rewards-only true value at mu0: its entropy bonus
    # (0.1 * 1.36 * 99 = 13.5), not an overestimate; at auto alpha's 1e-3 the same 11 is one
    plateau = plain_words([_row("Fixed", -0.1, 11.3, 10.9, 11.3, alpha=0.1), _row("Auto", -0.1, 11.3, 10.9, 11.3)])
    assert plateau.splitlines()[0].startswith("In short: Auto overestimated")


def _pt(obj) -> bytes:
    """What torch.save writes for `obj`: the archive loads every .pt file it copies."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _write_run(root, name: str, seed: int, scores, q_means, errs, alpha: float = 1e-3, **spec_fields):
    """A run directory with just what --summarize and --verdicts read (spec.json, metrics.csv)."""
    from dataclasses import asdict

    from agents.gridworld import GridRunSpec

    fields = {"agent": "ravl", "num_critics": 4, "eta": 1.0, "epochs": len(scores), **spec_fields}
    spec = GridRunSpec(k=10, seed=seed, **fields)
    d = root / name
    d.mkdir(parents=True)
    (d / "spec.json").write_text(json.dumps({**asdict(spec), "label": spec.label}))
    lines = ["epoch,score,q_mean,q_err_other,q_err_edge,alpha,entropy"]
    rows = zip(scores, q_means, errs, strict=True)
    lines += [f"{i + 1},{s},{q},{e},,{alpha},1.36" for i, (s, q, e) in enumerate(rows)]
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    return d


def test_verdicts_count_seeds_that_learn_stay_bounded_overestimate_and_do_both(tmp_path):
    from agents.study_verdicts import verdict_table

    # seed 0 learns within [0, 100]; seed 1 learns but its mean Q dipped to -232 on the way (not bounded);
    # seed 2 stays under the bound while 60 above the true values (edge-seeking, overestimating)
    _write_run(tmp_path, "a", 0, [10, 99], [50, 90], [-20, -5])
    _write_run(tmp_path, "b", 1, [10, 98], [-232, 85], [-200, -3])
    _write_run(tmp_path, "c", 2, [0, 0], [20, 60], [15, 60])
    _write_run(tmp_path, "d", 0, [0, -0.1], [10, 11.3], [10, 11.3], alpha=0.1, hidden=128)  # entropy plateau
    table = verdict_table(tmp_path)
    row = next(line for line in table.splitlines() if "w64" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:7] == ["0,1,2", "2/2/2", "2/3", "2/3", "1/3", "1/3"], cells
    assert "99, 50..90; 98, -232..85; 0, 20..60" in row
    plateau = next(line for line in table.splitlines() if "w128" in line)
    assert [c.strip() for c in plateau.strip("|").split("|")][3:7] == ["0/1", "1/1", "0/1", "0/1"]


def test_bounded_also_holds_at_the_edge_of_reach_states():
    """A blow-up confined to the ~1 % of edge-of-reach inputs is not hidden by a moderate overall mean Q."""
    from agents.study_verdicts import run_verdict

    a = np.array
    base = {"q_mean": a([40.0, 60.0]), "score": a([0.0, 0.0]), "q_err_other": a([1.0, 1.0]),
            "alpha": a([1e-3, 1e-3]), "entropy": a([1.36, 1.36]), "epoch": a([1.0, 2.0])}
    calm = {**base, "q_true_edge": a([np.nan, 30.0]), "q_err_edge": a([np.nan, 5.0])}
    hot = {**base, "q_true_edge": a([np.nan, 30.0]), "q_err_edge": a([np.nan, 250.0])}
    assert run_verdict(calm)["bounded"] and run_verdict(calm)["q_edge_max"] == 35.0
    assert not run_verdict(hot)["bounded"] and run_verdict(hot)["q_edge_max"] == 280.0
    assert run_verdict(base)["bounded"]  # runs without the edge columns: judged on the mean alone


def test_verdicts_name_a_directory_without_runs(tmp_path, capsys):
    from agents.study_verdicts import verdict_table

    with pytest.raises(FileNotFoundError, match="no runs"):
        verdict_table(tmp_path)
    assert main(["reproduce", "gridworld", "--verdicts", "--out", str(tmp_path / "missing")]) == 2
    assert re.search("no run directory", capsys.readouterr().err)


def test_fisher_greater_is_the_hypergeometric_tail():
    from agents.study_verdicts import fisher_greater

    stats = pytest.importorskip("scipy.stats")
    for a, n_a, b, n_b in [(3, 6, 2, 6), (0, 6, 2, 6), (6, 6, 0, 6), (5, 16, 9, 16), (2, 3, 0, 4)]:
        want = stats.fisher_exact([[a, n_a - a], [b, n_b - b]], alternative="greater").pvalue
        assert fisher_greater(a, n_a, b, n_b) == pytest.approx(want, rel=1e-12)
    with pytest.raises(ValueError, match="counts must satisfy"):
        fisher_greater(4, 3, 0, 3)


def test_compare_sets_two_settings_side_by_side(tmp_path, capsys):
    from agents.study_verdicts import compare_table

    for seed in range(4):  # eta = 1: every seed learns within the bound; eta = 0: every seed collapses
        _write_run(tmp_path, f"ravl_eta1_s{seed}", seed, [10, 99], [50, 90], [-20, -5])
        _write_run(tmp_path, f"ravl_eta0_s{seed}", seed, [0, 0], [50, 500], [40, 400], eta=0.0)
    table = compare_table(tmp_path, "ravl_eta1_*", "ravl_eta0_*")
    learned = next(line for line in table.splitlines() if line.startswith("| learned"))
    assert [c.strip() for c in learned.strip("|").split("|")] == ["learned", "4/4", "0/4", "0.014", "1.000"]
    assert "| overestimating | 0/4 | 4/4 | 1.000 | 0.014 |" in table
    with pytest.raises(ValueError, match="must match exactly one setting.*matches 2"):
        compare_table(tmp_path, "ravl_*", "ravl_eta0_*")
    assert main(["reproduce", "gridworld", "--compare", "a", "b", "--out", str(tmp_path)]) == 2
    assert re.search("--compare, --grid and --findings go with --verdicts", capsys.readouterr().err)
    assert main(["reproduce", "gridworld", "--verdicts", "--compare", "x*", "ravl_eta0_*", "--out", str(tmp_path)]) == 2
    assert re.search("matches 0: none", capsys.readouterr().err)


def test_grid_sets_the_k10_sweep_out_as_n_by_eta_matrices(tmp_path, capsys):
    from agents.study_verdicts import grid_tables

    sweep = {"epochs": 50}  # the k10-sweep setting (agents.gridworld_study.K10) but for N, eta and seed
    _write_run(tmp_path, "n3_e001_s0", 0, [10, 99], [50, 90], [-20, -5], num_critics=3, eta=0.01, **sweep)
    _write_run(tmp_path, "n3_e001_s1", 1, [0, 0], [20, 60], [15, 60], num_critics=3, eta=0.01, **sweep)
    _write_run(tmp_path, "sac_s0", 0, [0, 0], [50, 500], [40, 400], agent="sac", num_critics=2, eta=0.0, **sweep)
    _write_run(tmp_path, "n6_e3_s0", 0, [0, 0], [5, 6], [1, 1], num_critics=6, eta=3.0, **sweep)
    _write_run(tmp_path, "w128", 0, [10, 99], [50, 90], [-20, -5], num_critics=3, eta=0.0, hidden=128, **sweep)
    _write_run(tmp_path, "e40", 0, [10, 99], [50, 90], [-20, -5], num_critics=3, eta=0.0)  # 2 epochs: not E50
    text = grid_tables(tmp_path)

    def matrix(verdict):
        block = text.split(f"\n{verdict}:\n\n")[1].split("\n\n")[0].splitlines()
        head = [c.strip() for c in block[0].strip("|").split("|")][1:]
        return {(int(r.split("|")[1]), e): c.strip() for r in block[2:]
                for e, c in zip(head, r.strip("|").split("|")[1:], strict=True)}

    learned, over = matrix("learned"), matrix("overestimating")
    assert learned[(3, "0.01")] == "1/2" and over[(3, "0.01")] == "1/2"
    assert learned[(2, "0")] == "0/1" and over[(2, "0")] == "1/1"
    assert learned[(6, "3")] == "0/1"  # a size and weight outside the sweep's grid get a row and a column
    assert learned[(3, "0")] == "-" and learned[(10, "10")] == "-"  # width 128 and 2-epoch runs are other settings
    main(["reproduce", "gridworld", "--verdicts", "--grid", "--out", str(tmp_path)])
    assert capsys.readouterr().out.strip() == text.strip()
    assert main(["reproduce", "gridworld", "--verdicts", "--grid", "--compare", "a", "b", "--out", str(tmp_path)]) == 2
    assert re.search("are views of --verdicts: give one", capsys.readouterr().err)


def test_archiving_finished_runs_skips_unfinished_and_live_claimed_ones(tmp_path, capsys):
    import os
    import socket

    src, dst = tmp_path / "runs", tmp_path / "archive"
    dead = {"pid": 2**22 + 12345, "host": socket.gethostname()}  # above Linux's default pid_max: no such process
    for name, history, owner in [("done", True, None), ("short", False, None),
                                 ("training", True, {"pid": os.getpid(), "host": socket.gethostname()}),
                                 ("stale", True, dead)]:
        d = _write_run(src, name, 0, [10, 99], [50, 90], [-20, -5])
        if history:
            (d / "history.pt").write_bytes(_pt("h"))
        if owner:
            (d / "claim").write_text(json.dumps(owner))
    assert main(["reproduce", "gridworld", "--out", str(src), "--archive", str(dst), "--finished"]) == 0
    assert "archived 2 run(s)" in capsys.readouterr().out
    assert sorted(p.name for p in dst.iterdir() if not p.name.startswith(".")) == ["done", "stale"]  # (.claims.lock)
    assert not (dst / "stale" / "claim").exists()  # claims are not archived
    from agents.study_archive import archive_runs

    assert archive_runs(src, tmp_path / "all") == ["done", "short", "stale", "training"]
    assert main(["reproduce", "gridworld", "--out", str(src), "--finished"]) == 2
    assert re.search("--finished goes with --archive", capsys.readouterr().err)


def test_archiving_never_replaces_a_finished_copy_by_a_restarted_run_and_swaps_whole_dirs(tmp_path):
    from agents.study_archive import archive_runs
    from eor_envs.atomic import atomic_replace_dir as _replace_dir

    src, dst = tmp_path / "runs", tmp_path / "archive"
    d = _write_run(src, "run", 0, [10, 99], [50, 90], [-20, -5])
    (d / "history.pt").write_bytes(_pt("h"))
    (d / "policy.pt").write_bytes(_pt("old policy"))
    assert archive_runs(src, dst) == ["run"]
    (d / "history.pt").unlink()  # started over (--no-resume): unfinished, one epoch so far
    (d / "policy.pt").unlink()
    (d / "metrics.csv").write_text((d / "metrics.csv").read_text().splitlines()[0] + "\n")
    assert archive_runs(src, dst) == []
    assert (dst / "run" / "policy.pt").read_bytes() == _pt("old policy") and (dst / "run" / "history.pt").exists()
    import eor_envs.atomic as atomic

    real = os.rename

    def failing(a, b):  # the new copy cannot be moved into place: the old one must come back
        if "new-" in str(a):
            raise OSError("disk full")
        return real(a, b)

    atomic.os.rename = failing
    try:
        with pytest.raises(OSError, match="disk full"):
            _replace_dir(dst / "run", {"metrics.csv": b"epoch\n"})
    finally:
        atomic.os.rename = real
    assert (dst / "run" / "policy.pt").read_bytes() == _pt("old policy")
    # a crash between the swap's two renames leaves the old copy aside: the next swap of that run restores it first
    work = dst / ".archive-tmp"
    work.mkdir()
    os.rename(dst / "run", work / "run.old")
    _replace_dir(dst / "run", {"metrics.csv": b"epoch\n"})
    assert sorted(p.name for p in (dst / "run").iterdir()) == ["metrics.csv"]  # exactly the new files
    assert not work.exists()


def test_a_negative_entropy_lowers_the_allowance_below_the_rewards_only_value():
    from agents.gridworld_report import overestimates

    # alpha 0.25, entropy -2.4: the soft value lies ~59 below the rewards-only one, so a critic 9 above the latter
    # is ~68 above its own target (ravl_k5_N3_eta10_w64_..._s1 in the archive); with H = +1.36 the same 9 is not
    assert overestimates(9.3, 0.25, -2.4) and not overestimates(9.3, 0.25, 1.36)
    assert not overestimates(9.3, 1e-3, -2.0) and overestimates(10.5, 1e-3, -2.0)


def test_a_run_continued_to_more_epochs_does_not_replace_its_finished_archived_copy(tmp_path):
    from agents.gridworld import GridRunSpec
    from agents.study_archive import archive_runs

    src, dst = tmp_path / "runs", tmp_path / "archive"
    d = _write_run(src, "run", 0, [10, 99], [50, 90], [-20, -5])  # finished at its 2 epochs
    (d / "history.pt").write_bytes(_pt("h"))
    assert archive_runs(src, dst) == ["run"]
    spec = json.loads((d / "spec.json").read_text())
    (d / "spec.json").write_text(json.dumps({**spec, "epochs": 4}))  # continued (run names omit epochs) ...
    (d / "history.pt").unlink()  # ... and training: its final files are gone until it ends
    assert archive_runs(src, dst) == []
    archived = GridRunSpec.from_json(json.loads((dst / "run" / "spec.json").read_text()))
    assert archived.epochs == 2 and (dst / "run" / "history.pt").exists()
