"""The `eor` command. Each subcommand lives in a module exposing `add_parser(subparsers, command)`,
which adds that one command with `set_defaults(func=...)`;
modules are imported only when their command is used, so `eor --help` stays fast and the agents
(torch) are never imported for environment-only commands."""

from __future__ import annotations

import argparse
import importlib
import math
import os
import pickle
import sys

from .evaluation import MAX_SEED

# command -> module defining add_parser(subparsers, command); `args.func(args)` runs the command.
COMMANDS = {
    "reproduce": "agents.reproduce_cli",
    "train": "agents.train_cli",
    "datasets": "eor_envs.data.cli",
    "evaluate": "eor_envs.evaluation",
    "submit": "eor_envs.leaderboard",
    "leaderboard": "eor_envs.leaderboard",
    "model": "eor_envs.learned.cli",
}


# A seed fits an int32, so every RNG it is passed to (numpy, torch, Gymnasium) takes it; and it is at most
# evaluate()'s largest seed, since a training run evaluates with its own seed (a larger one failed only there).
SEED_MAX = MAX_SEED


def count(minimum: int = 1, maximum: int | None = None):
    """An argparse type: an int >= minimum (`--epochs 0` is refused up front, not read as 'the default') and
    <= maximum when given (`seed()` for seeds)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value
    parse.__name__ = f"integer >= {minimum}"
    return parse


def seed() -> callable:
    """An argparse type for a seed: an int in [0, SEED_MAX]."""
    return count(0, SEED_MAX)


def nonnegative(text: str) -> float:
    """An argparse type: a finite float >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def directory(text: str) -> str:
    """An argparse type for an output directory (`--out`): an existing file there, or above it, is refused up
    front (mkdir would raise a bare FileExistsError after the work began)."""
    from .atomic import file_in_the_way

    if text == "":
        raise argparse.ArgumentTypeError("is empty; give a directory")
    blocking = file_in_the_way(text)
    if blocking is not None:
        raise argparse.ArgumentTypeError(f"{blocking} is a file, not a directory")
    return text


def record_defaults(parser: argparse.ArgumentParser, dests) -> None:
    """Keep the defaults of the flags `dests` in the parsed namespace (`args.flag_defaults`), so that a command
    with several actions can refuse a flag its action does not read (`refuse_unused`)."""
    parser.set_defaults(flag_defaults={d: parser.get_default(d) for d in dests})


def refuse_unused(args: argparse.Namespace, action: str, reads) -> None:
    """SystemExit naming every flag given (set to other than its default) that `action` does not read, instead of
    ignoring it: `--epochs 70` beside a summary would otherwise look as if it changed what is shown."""
    unused = [f"--{d.replace('_', '-')}" for d, default in args.flag_defaults.items()
              if d not in reads and getattr(args, d) != default]
    if unused:
        raise SystemExit(f"{action} does not read {', '.join(unused)}: {'it' if len(unused) == 1 else 'they'} "
                         "would be ignored")


# What a user's bad input raises deep inside a command (a file that is not a checkpoint, a results file
# without a field, an output path that is a directory, a policy of the wrong input size): main() prints its
# message as the command's error instead of a traceback; EOR_TRACEBACK=1 shows the traceback.
USER_ERRORS = (ValueError, OSError, KeyError, RuntimeError, EOFError, pickle.UnpicklingError)


RESUMABLE = ("train", "reproduce", "model")  # commands whose runs checkpoint as they go


def _message(err: BaseException) -> str:
    if isinstance(err, KeyError):
        return f"missing key {err.args[0]!r}" if err.args else "missing key"
    return f"{type(err).__name__}: {err}" if isinstance(err, OSError | RuntimeError | EOFError) else str(err)


def command_name(args: argparse.Namespace) -> str:
    """'eor model eval', 'eor leaderboard build', 'eor evaluate': the command as typed, for its error lines
    (commands with actions name their subparser's dest `action`)."""
    action = getattr(args, "action", None)
    return f"eor {args.command}{f' {action}' if isinstance(action, str) else ''}"


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="eor", description="The edge-of-reach benchmark.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = argv[0] if argv and not argv[0].startswith("-") else None
    for command, module in COMMANDS.items():
        if wanted is not None and command != wanted:  # only the command being run imports its module
            sub.add_parser(command, help=f"(see `eor {command} --help`)")
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as err:
            if err.name is None or not module.startswith(err.name):
                raise
            continue  # that part of eor is not in this checkout yet
        mod.add_parser(sub, command)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a closed pipe shows up here, not at interpreter exit
    except BrokenPipeError:
        # `eor ... | head`: the reader left. Say nothing (as `cat` does) and point stdout at /dev/null so
        # the interpreter's own final flush does not print a traceback; 141 = 128 + SIGPIPE, the shell's code.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:  # Ctrl-C: a user's stop, not a crash; training commands resume from their checkpoint
        if os.environ.get("EOR_TRACEBACK"):
            raise
        resumes = " (started again, it resumes from its last checkpoint)" if args.command in RESUMABLE else ""
        print(f"{command_name(args)}: interrupted{resumes}", file=sys.stderr)
        return 130  # 128 + SIGINT, the shell's code
    except SystemExit as stop:
        if not isinstance(stop.code, str):  # sys.exit(n), a worker's signal exit: as they are
            raise
        # a command's own refusal, `raise SystemExit("...")`: the same form and exit code as argparse's
        print(f"{command_name(args)}: error: {stop.code.removeprefix('error: ')}", file=sys.stderr)
        return 2
    except USER_ERRORS as err:
        if os.environ.get("EOR_TRACEBACK"):
            raise
        print(f"{command_name(args)}: error: {_message(err)}\n(EOR_TRACEBACK=1 shows where it was raised)",
              file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    sys.exit(main())
