"""`eor reproduce gridworld` end to end on a tiny budget: every output is written."""

from __future__ import annotations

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
