"""Tables in the study docs that are printed from the archive, kept current by one command.

docs/gridworld_study.md holds tables that `eor reproduce gridworld --summarize / --verdicts / --grid` print from
the archived runs (`results/gridworld/`). Pasting them by hand let them drift from the archive; a block

    <!-- generated: --verdicts -->
    | setting | seeds | ... |
    <!-- end generated -->

names what fills it instead, and `python -m agents.study_docs docs/gridworld_study.md` rewrites every block from
the archive (atomically: the doc is written to a temp file, then renamed), `--check` lists the stale ones and
exits 1 (a test runs it, so an archive change without its doc change fails CI). Sources:

- `--verdicts`: `eor reproduce gridworld --verdicts` (agents.study_verdicts.verdict_table);
- `--verdicts --grid`: the k = 10 sweep as N x eta matrices (grid_tables);
- `--verdicts --findings`: the README's findings counted, each claim checked (agents.study_findings);
- `--verdicts --compare A B`: two settings side by side (compare_table; A, B shell patterns, quoted as in a shell);
- `--summarize GROUP`: that study group's table of `--summarize` (agents.gridworld_report.summarize);
- `eor train --summarize [--findings] [--archive-dir DIR]`: the offline (MuJoCo) archive, results/offline/ by
  default, as `eor train --summarize` prints it (agents.offline_archive.offline_table; docs/offline.md), or the
  README's MuJoCo findings checked over it (agents.offline_findings).

Everything outside the blocks is left as it is: the hand-written rows of runs made before the archive existed
stay beside the generated ones, in tables under a line starting "Earlier rows, not in the archive". When a rerun
puts a setting into the archive and its generated row equals such an earlier row cell for cell (the earlier
label's trailing "(note)" aside), the earlier row says nothing more: `--drop-repeated` removes those rows
(`repeated_rows` finds them, within the same "#" section), and `--check` counts them as stale too.
"""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

from eor_envs.atomic import atomic_write_text

ARCHIVE = Path("results/gridworld")
_OPEN = re.compile(r"^<!-- generated: (?P<source>.*?) -->$")
_CLOSE = "<!-- end generated -->"
EARLIER = "Earlier rows, not in the archive"


def blocks(text: str) -> list[tuple[str, int, int]]:
    """(source, first body line, end marker line) of every generated block, line indices into text's lines;
    a ValueError names the line of a block left open, a stray end marker, or a nested block."""
    out, lines, start = [], text.split("\n"), None
    for i, line in enumerate(lines):
        if opened := _OPEN.match(line):
            if start is not None:
                raise ValueError(f"line {i + 1}: a generated block opens inside the one opened at line {start[1]}")
            start = (opened["source"], i + 1)
        elif line == _CLOSE:
            if start is None:
                raise ValueError(f"line {i + 1}: '{_CLOSE}' without a '<!-- generated: ... -->' before it")
            out.append((start[0], start[1], i))
            start = None
    if start is not None:
        raise ValueError(f"line {start[1]}: generated block '{start[0]}' is never closed with '{_CLOSE}'")
    return out


def render(source: str, archive: Path, memo: dict | None = None) -> str:
    """The text that fills a block with this source, from the runs under `archive`; `memo` keeps the
    `--summarize` output (~8 s over the archive) for the other blocks of one refresh."""
    from .gridworld_report import summarize
    from .study_findings import findings_table
    from .study_verdicts import compare_table, grid_tables, verdict_table

    words = shlex.split(source)
    if words == ["--verdicts"]:
        return verdict_table(archive)
    if words == ["--verdicts", "--grid"]:
        return grid_tables(archive)
    if words == ["--verdicts", "--findings"]:
        return findings_table(archive)
    if len(words) == 4 and words[:2] == ["--verdicts", "--compare"]:
        return compare_table(archive, words[2], words[3])
    if len(words) == 2 and words[0] == "--summarize":
        memo = {} if memo is None else memo
        if "summary" not in memo:
            memo["summary"] = summarize(archive)
        sections = dict(_sections(memo["summary"]))
        if words[1] not in sections:
            raise ValueError(f"--summarize has no group {words[1]!r} under {archive} (groups: {', '.join(sections)})")
        return sections[words[1]]
    if words[:3] == ["eor", "train", "--summarize"]:
        from .offline_archive import ARCHIVE as OFFLINE
        from .offline_archive import offline_table
        from .offline_findings import findings_table
        rest, table = words[3:], offline_table
        if rest[:1] == ["--findings"]:
            rest, table = rest[1:], findings_table
        if rest == [] or len(rest) == 2 and rest[0] == "--archive-dir":
            return table(Path(rest[1]) if rest else OFFLINE)
    raise ValueError(f"unknown generated-block source {source!r}: one of '--verdicts', '--verdicts --grid', "
                     "'--verdicts --findings', '--verdicts --compare A B', '--summarize GROUP', "
                     "'eor train --summarize [--findings] [--archive-dir DIR]'")


def _sections(summary: str) -> list[tuple[str, str]]:
    """(group, table) of `summarize`'s '#### group' sections."""
    parts = re.split(r"^#### (.+)$", summary, flags=re.M)[1:]
    return [(g.strip(), body.strip()) for g, body in zip(parts[::2], parts[1::2], strict=True)]


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _is_row(line: str) -> bool:
    """A table body row: not a header (its first cell names a column) nor the |---| rule under it."""
    return line.startswith("| ") and not set(line) <= set("|-: ") and _cells(line)[0] not in ("agent", "setting")


def _base_label(label: str) -> str:
    """An earlier row's setting label without the note an earlier session appended, e.g. ' (to epoch 60)'."""
    head, sep, rest = label.partition("] ")
    return head + sep + rest.split(" (", 1)[0] if sep else label


def repeated_rows(text: str) -> list[int]:
    """Line indices of earlier (hand-kept) table rows that a generated table in the same section now prints
    exactly: same setting, same cells."""
    lines = text.split("\n")
    inside = {i for _, first, end in blocks(text) for i in range(first, end)}
    generated: dict[int, dict[str, list[str]]] = {}
    earlier: list[tuple[int, int]] = []  # (section, line index)
    section, in_earlier = 0, False
    for i, line in enumerate(lines):
        if line.startswith("#"):
            section, in_earlier = i, False
        elif i in inside:
            if _is_row(line):
                generated.setdefault(section, {})[_cells(line)[0]] = _cells(line)[1:]
        elif line.startswith(EARLIER):
            in_earlier = True
        elif in_earlier and _is_row(line):
            earlier.append((section, i))
        elif in_earlier and not line.startswith("|") and lines[i - 1].startswith("|"):
            in_earlier = False  # the first line after the earlier table ends it: a later table is not earlier rows
    return [i for sec, i in earlier
            if generated.get(sec, {}).get(_base_label(_cells(lines[i])[0])) == _cells(lines[i])[1:]]


def without_repeated(text: str) -> tuple[str, int]:
    """text without its repeated earlier rows, and how many there were."""
    drop = set(repeated_rows(text))
    return "\n".join(line for i, line in enumerate(text.split("\n")) if i not in drop), len(drop)


def refreshed(text: str, archive: Path) -> tuple[str, list[str]]:
    """text with every block refilled from `archive`, and the sources of the blocks whose text changed."""
    lines, stale, done, memo = text.split("\n"), [], 0, {}
    out: list[str] = []
    for source, first, end in blocks(text):
        body = render(source, archive, memo).strip("\n").split("\n")
        if lines[first:end] != body:
            stale.append(source)
        out += lines[done:first] + body
        done = end
    return "\n".join(out + lines[done:]), stale


def refresh(doc: Path, archive: Path = ARCHIVE, check: bool = False,
            drop_repeated: bool = False) -> tuple[list[str], int]:
    """Refill doc's blocks (unless check; and drop its repeated earlier rows if drop_repeated): the sources of
    the blocks that were stale, and how many earlier rows the archive repeats (that were, if dropped)."""
    text = doc.read_text()
    new, stale = refreshed(text, archive)
    if drop_repeated and not check:
        new, repeated = without_repeated(new)
    else:
        repeated = len(repeated_rows(new))
    if new != text and not check:
        atomic_write_text(doc, new)  # (the umask's mode, as any written file: mkstemp's 0600 is not kept)
    return stale, repeated


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.study_docs", description=__doc__.split("\n")[0])
    parser.add_argument("docs", nargs="+", type=Path, help="markdown files with generated blocks")
    parser.add_argument("--archive", type=Path, default=ARCHIVE, help="the runs the tables come from")
    parser.add_argument("--check", action="store_true", help="only list stale blocks; exit 1 if any")
    parser.add_argument("--drop-repeated", action="store_true",
                        help="remove earlier rows that the archive's generated rows now repeat exactly")
    args = parser.parse_args(argv)
    if not args.archive.is_dir():
        parser.error(f"no archive directory {args.archive}")
    stale_any = False
    for doc in args.docs:
        try:
            stale, repeated = refresh(doc, args.archive, check=args.check, drop_repeated=args.drop_repeated)
        except (OSError, ValueError) as e:
            parser.error(f"{doc}: {e}")
        stale_any |= bool(stale) or bool(repeated)
        verb = "stale" if args.check else "refreshed"
        print(f"{doc}: {len(stale)} block(s) {verb}" + "".join(f"\n  {s}" for s in stale))
        if repeated:
            done = args.drop_repeated and not args.check
            print(f"{doc}: {repeated} earlier row(s) repeated exactly by the archive"
                  + (", removed" if done else "; --drop-repeated removes them"))
    return 1 if args.check and stale_any else 0


if __name__ == "__main__":
    raise SystemExit(main())
