"""Every `eor ...` command the README and docs/ show names a real subcommand and real flags.

The pages quote ~100 command lines; a renamed or dropped flag would leave them lying to the user who copies
one. This parses each quoted command against the CLI's own argparse tree (`eor_envs.cli.build_parser`)
without running it: each word that names a subcommand descends into it, and each `--flag` must be an option
of the (sub)command it follows. Placeholders (ID, RUN_DIR, <run dir>, ...) are positional and not checked.
"""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

from eor_envs.cli import COMMANDS, build_parser

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
_INLINE = re.compile(r"`((?:\.venv/bin/)?eor [^`]+)`")
_CODE_LINE = re.compile(r"^\s*(?:\$ )?((?:\.venv/bin/)?eor \S.*)$")


def documented_commands(page: Path) -> list[tuple[int, str]]:
    """(line number, command) of every `eor ...` in inline code and every line of a fenced block that starts
    with `eor ` (a trailing backslash joins the next line; `# comments` are dropped)."""
    out, fenced, pending = [], False, None
    for n, line in enumerate(page.read_text().split("\n"), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            if pending is not None:
                pending = (pending[0], pending[1] + " " + line.strip())
            elif m := _CODE_LINE.match(line):
                pending = (n, m[1])
            if pending is not None:
                if pending[1].endswith("\\"):
                    pending = (pending[0], pending[1][:-1])
                    continue
                out.append((pending[0], pending[1].split(" #")[0].strip()))
                pending = None
        else:
            out += [(n, m[1]) for m in _INLINE.finditer(line)]
    return out


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return {name: p for a in parser._actions if isinstance(a, argparse._SubParsersAction)
            for name, p in a.choices.items()}


def problems(command: str) -> list[str]:
    """What in `command` the CLI does not know: an unknown subcommand or a flag its (sub)command lacks."""
    try:
        words = shlex.split(command)
    except ValueError:
        words = command.split()
    words = words[1:]  # "eor"
    if not words or not re.fullmatch(r"[a-z][a-z-]*", words[0]):
        return []  # `eor --help`, or a placeholder such as `eor COMMAND: error: ...`
    if words[0] not in COMMANDS:
        return [f"no command {words[0]!r}"]
    parser, path, bad = _subparsers(build_parser(words[:1]))[words[0]], ["eor", words[0]], []
    for word in words[1:]:
        subs = _subparsers(parser)
        # "list/build/verify/info" and "{ravl,mopo}" quote several choices at once
        several = re.fullmatch(r"\{?[\w-]+([/,][\w-]+)+}?", word)
        choices = re.split(r"[/,]", word.strip("{}")) if several else [word]
        if subs and all(c in subs for c in choices):
            parser, path = subs[choices[0]], path + [choices[0]]
        elif word.startswith("--") and len(word) > 2:
            flag = word.split("=", 1)[0]
            if flag not in parser._option_string_actions:
                bad.append(f"`{' '.join(path)}` has no option {flag}")
    return bad


def _cases():
    return [pytest.param(page, n, cmd, id=f"{page.name}:{n}") for page in PAGES for n, cmd in documented_commands(page)]


def test_the_pages_quote_commands_at_all():
    """The collector finds the commands (a broken regex would make the next test pass vacuously)."""
    found = {page.name: len(documented_commands(page)) for page in PAGES}
    assert found["README.md"] >= 10 and sum(found.values()) >= 60, found


@pytest.mark.parametrize("page, line, command", _cases())
def test_a_documented_command_names_real_subcommands_and_flags(page, line, command):
    assert problems(command) == [], f"{page.name}:{line}: {command}"


@pytest.mark.parametrize("command, problem", [
    ("eor nonesuch --x", "no command 'nonesuch'"),
    ("eor reproduce gridworld --no-such-flag", "`eor reproduce` has no option --no-such-flag"),
    ("eor datasets build --force --nope", "`eor datasets build` has no option --nope"),
    ("eor model train --epochs=3", "`eor model train` has no option --epochs"),
])
def test_a_wrong_flag_or_command_is_named(command, problem):
    assert problem in problems(command)


def test_flags_are_checked_against_the_subcommand_they_follow():
    assert problems("eor datasets build --force") == []
    assert problems("eor datasets list/build/verify/info") == []
    assert problems("eor datasets --force") != []  # --force belongs to `build`, not to `datasets`


def _action_checks() -> dict:
    from agents import reproduce, train_cli
    return {"train": train_cli.check_flags, "reproduce": reproduce.check_flags}


def _parsed_action_commands():
    """(case, parsed args) of each documented `eor train`/`eor reproduce` command whose placeholders parse
    (`eor train ALGO ...` does not: its flags' names are checked above only)."""
    import contextlib
    import io

    out = []
    for case in _cases():
        words = shlex.split(case.values[2])[1:]
        if words[:1] in (["train"], ["reproduce"]):
            try:
                with contextlib.redirect_stderr(io.StringIO()):  # argparse's usage message for the others
                    out.append((case, build_parser(words[:1]).parse_args(words)))
            except SystemExit:
                pass
    return out


@pytest.mark.parametrize("page, line, command, args", [pytest.param(*c.values, a, id=c.id)
                                                        for c, a in _parsed_action_commands()])
def test_a_documented_command_gives_its_action_only_flags_it_reads(page, line, command, args):
    """`eor train` and `eor reproduce` refuse a flag their action would ignore: no page may show one."""
    _action_checks()[args.command](args)  # SystemExit names the flag


def test_the_action_check_sees_the_documented_commands():
    """Most of the pages' train/reproduce commands parse (else the test above would check nothing)."""
    assert len(_parsed_action_commands()) >= 30
