"""Generated tables in the study docs: refilled from the archive, everything else kept, bad blocks named,
and the study page's own tables current with results/gridworld."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.study_docs import blocks, main, refresh, refreshed, render, repeated_rows
from agents.study_verdicts import verdict_table

REPO = Path(__file__).resolve().parents[2]
ARCHIVE = REPO / "results" / "gridworld"
RUNS = ("sac_k5_N2_eta0_w64_r50000_G1000_s1", "oracle_k10_N2_eta0_w64_r50000_G1000_s0")


@pytest.fixture
def small_archive(tmp_path: Path) -> Path:
    """Two archived runs, linked into a temp archive (the verdicts over them take well under a second)."""
    root = tmp_path / "archive"
    root.mkdir()
    for name in RUNS:
        assert (ARCHIVE / name).is_dir(), f"archived run {name} missing"
        (root / name).symlink_to(ARCHIVE / name)
    return root


def _doc(body: str) -> str:
    return f"# Title\n\nprose before\n\n<!-- generated: --verdicts -->\n{body}\n<!-- end generated -->\n\nprose after\n"


def test_a_block_is_refilled_from_the_archive_and_the_prose_around_it_kept(small_archive, tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(_doc("| an old table |"))
    assert refresh(doc, small_archive) == (["--verdicts"], 0)
    text = doc.read_text()
    assert text == _doc(verdict_table(small_archive).strip("\n"))
    assert "| an old table |" not in text and "SAC [k=5]" in text and "SAC-OraclePatch [k=10]" in text
    assert refresh(doc, small_archive) == ([], 0)  # now current: nothing to do
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_check_reports_stale_blocks_and_leaves_the_file_alone(small_archive, tmp_path, capsys):
    doc = tmp_path / "doc.md"
    doc.write_text(_doc("| an old table |"))
    assert main([str(doc), "--archive", str(small_archive), "--check"]) == 1
    assert "1 block(s) stale" in capsys.readouterr().out
    assert doc.read_text() == _doc("| an old table |")
    assert main([str(doc), "--archive", str(small_archive)]) == 0
    assert main([str(doc), "--archive", str(small_archive), "--check"]) == 0


_EARLIER_DOC = """# Group A

<!-- generated: --summarize g -->
| agent | seeds | score |
|---|---|---|
| SAC [k=5] w64 | 3 | 1.0 |
| RAVL [k=5] w64 | 2 | 5.0 |
<!-- end generated -->

Earlier rows, not in the archive (kept as printed):

| agent | seeds | score |
|---|---|---|
| SAC [k=5] w64 (to epoch 30) | 3 | 1.0 |
| RAVL [k=5] w64 | 1 | 5.0 |
| SAC-N [k=5] w64 | 3 | 1.0 |

prose after the table.

| agent | seeds | score |
|---|---|---|
| SAC [k=5] w64 | 3 | 1.0 |

# Group B

Earlier rows, not in the archive:

| agent | seeds | score |
|---|---|---|
| RAVL [k=5] w64 | 2 | 5.0 |
"""


def test_earlier_rows_the_archive_repeats_exactly_are_found_and_only_those(tmp_path, monkeypatch):
    lines = _EARLIER_DOC.split("\n")
    # the SAC row equals its generated row once its note is set aside; RAVL differs in seeds; SAC-N has no
    # generated row; the table after the prose is not an earlier one; group B's RAVL row equals group A's
    # generated one, but in another section
    assert [lines[i] for i in repeated_rows(_EARLIER_DOC)] == ["| SAC [k=5] w64 (to epoch 30) | 3 | 1.0 |"]
    doc = tmp_path / "doc.md"
    doc.write_text(_EARLIER_DOC)
    monkeypatch.setattr("agents.study_docs.refreshed", lambda text, archive: (text, []))  # blocks as they are
    assert refresh(doc, tmp_path, check=True) == ([], 1) and doc.read_text() == _EARLIER_DOC
    assert refresh(doc, tmp_path) == ([], 1) and doc.read_text() == _EARLIER_DOC  # kept unless asked
    assert main([str(doc), "--archive", str(tmp_path), "--check"]) == 1
    assert refresh(doc, tmp_path, drop_repeated=True) == ([], 1)
    assert doc.read_text() == _EARLIER_DOC.replace("| SAC [k=5] w64 (to epoch 30) | 3 | 1.0 |\n", "")
    assert main([str(doc), "--archive", str(tmp_path), "--check"]) == 0


def test_summarize_blocks_take_one_group_of_the_summary(small_archive):
    text = render("--summarize main-k5", small_archive)
    assert text.startswith("| agent |") and "SAC [k=5]" in text and "[k=10]" not in text
    with pytest.raises(ValueError, match="no group 'nonesuch'"):
        render("--summarize nonesuch", small_archive)


@pytest.mark.parametrize("text, problem", [
    ("<!-- generated: --verdicts -->\n| t |\n", "line 1: generated block '--verdicts' is never closed"),
    ("| t |\n<!-- end generated -->\n", "line 2: '<!-- end generated -->' without"),
    ("<!-- generated: --verdicts -->\n<!-- generated: --verdicts --grid -->\n<!-- end generated -->\n",
     "line 2: a generated block opens inside the one opened at line 1"),
])
def test_malformed_blocks_are_named_by_line(text, problem):
    with pytest.raises(ValueError, match=problem):
        blocks(text)


def test_an_unknown_source_is_refused_naming_the_known_ones(small_archive):
    with pytest.raises(ValueError, match="unknown generated-block source '--plot'.*'--summarize GROUP'"):
        refreshed("<!-- generated: --plot -->\n<!-- end generated -->", small_archive)


def test_the_cli_names_a_missing_archive(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path / "doc.md"), "--archive", str(tmp_path / "nowhere")])
    assert "no archive directory" in capsys.readouterr().err


def test_the_study_page_tables_match_the_archive():
    """Archiving runs without refreshing the page (`make study-docs`) fails here, naming the stale tables."""
    doc = REPO / "docs" / "gridworld_study.md"
    assert len(blocks(doc.read_text())) >= 3
    assert refresh(doc, ARCHIVE, check=True) == ([], 0), "run `make study-docs` (--drop-repeated) after archiving runs"


def test_the_offline_pages_archive_table_matches_results_offline(monkeypatch):
    """docs/offline.md's table of the MuJoCo archive: `eor train --archive` without `make study-docs` fails here."""
    monkeypatch.chdir(REPO)  # the second block names its archive relative to the checkout's root
    doc = REPO / "docs" / "offline.md"
    assert [source for source, _, _ in blocks(doc.read_text())] == [
        "eor train --summarize", "eor train --summarize --archive-dir results/offline_20",
        "eor train --summarize --archive-dir results/offline_50",
        "eor train --summarize --archive-dir results/offline_70"]
    assert refresh(doc, ARCHIVE, check=True) == ([], 0), "run `make study-docs` after `eor train --archive`"


def test_the_pages_archive_reading_example_runs_and_agrees_with_the_findings(monkeypatch, capsys):
    """docs/gridworld_study.md's standard-library example over results/gridworld prints row j's counts."""
    import re

    from agents.study_findings import FINDINGS, finding_counts

    text = (REPO / "docs" / "gridworld_study.md").read_text()
    code = re.search(r"## Reading the archive yourself.*?```python\n(.*?)```", text, re.S)
    assert code, "the page lost its 'Reading the archive yourself' example"
    monkeypatch.chdir(REPO)
    exec(compile(code[1], "gridworld_study.md", "exec"), {})
    row = next(c for c in finding_counts(ARCHIVE, tuple(f for f in FINDINGS if f.key == "j")))
    assert capsys.readouterr().out.strip() == f"{row['n']} seeds; {row['learned']} learned"
