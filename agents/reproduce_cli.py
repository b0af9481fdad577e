"""The `eor reproduce` command line; `agents.reproduce` holds what it runs (its docstring is the help text)."""

from __future__ import annotations

import argparse

from eor_envs.cli import count, directory, nonnegative, record_defaults

from . import reproduce
from .gridworld import AGENTS
from .train_cli import CORL_HELP


def _agents(text: str) -> str:
    """--agents: a comma-separated subset of sac,oracle,ravl."""
    names = text.split(",")
    if unknown := [a for a in names if a not in AGENTS]:
        raise argparse.ArgumentTypeError(f"unknown agent(s) {', '.join(map(repr, unknown))}: choose from "
                                         f"{','.join(AGENTS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"an agent is named twice in {text!r}")
    return text


class _SeedCount(argparse.Action):
    """`--seeds N`: how many seeds per agent (seeds 0 .. N-1). `eor train` and `eor evaluate` take seed numbers
    instead, so a list copied from them is refused by name here, not read as a count or as "unrecognized"."""

    def __call__(self, parser, namespace, values, option_string=None):
        if len(values) > 1:
            given = " ".join(map(str, values))
            parser.error(f"--seeds is a count here: N seeds per agent, seeds 0 .. N-1 (got {given}; `eor train` and "
                         "`eor evaluate` take seed numbers)")
        if values[0] < 1:  # checked here, after the list: `--seeds 0 1 2` (seed numbers) gets the message above
            parser.error(f"argument --seeds: must be >= 1, got {values[0]}")
        setattr(namespace, self.dest, values[0])


def add_parser(subparsers, command: str) -> None:
    p = subparsers.add_parser(command, help="reproduce the paper's grid-world edge-of-reach experiment",
                              description=reproduce.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", choices=["gridworld"])
    p.add_argument("--preset", choices=[*sorted(reproduce.PRESETS), "study"], default="demo")
    p.add_argument("--seeds", type=count(-(2**63)), nargs="+", action=_SeedCount, default=None, metavar="N",
                   help="how many seeds per agent, seeds 0 .. N-1 (default: preset; a count, unlike eor train's "
                        "and eor evaluate's seed numbers)")
    p.add_argument("--agents", type=_agents, default="sac,oracle,ravl",
                   help="comma-separated subset of sac,oracle,ravl")
    p.add_argument("--epochs", type=count(), default=None)
    p.add_argument("--k", type=count(), default=None, help="rollout length (default: preset)")
    p.add_argument("--hidden", type=count(), default=None)
    p.add_argument("--rollouts", type=count(), default=None, help="rollouts per epoch")
    p.add_argument("--updates", type=count(), default=None, help="updates per epoch")
    p.add_argument("--ravl-critics", type=count(2), default=None)
    p.add_argument("--ravl-eta", type=nonnegative, default=None)
    p.add_argument("--jobs", type=count(), default=2, help="runs in parallel (one process each)")
    p.add_argument("--threads", type=count(), default=1,
                   help="torch threads per run (default 1: one core each); --jobs 1 --threads 2 puts one long run "
                        "on two cores (RAVL at --preset paper's width 256: ~60 s per epoch on 2 free cores). "
                        "Reproducible at a given count; RAVL's numbers differ in the last bits between counts")
    p.add_argument("--device", default="cpu")
    p.add_argument("--manual-grad", action="store_true",
                   help="hand-derived critic and actor gradients (SACConfig(manual_critic_grad=True)): the same "
                        "losses, 1.05-1.15x faster updates at width 64, ~1.25x at width 256; runs are tagged _mg")
    p.add_argument("--corl", action="store_true", help=CORL_HELP)
    p.add_argument("--out", type=directory, default="runs/gridworld", help="default: %(default)s")
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--summarize", action="store_true", help="only print the table of every run under --out")
    p.add_argument("--verdicts", action="store_true",
                   help="only print, per setting of every run under --out, in how many seeds it learned, stayed "
                        "bounded, overestimated, and did both (agents.study_verdicts)")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), default=None,
                   help="with --verdicts: only set two settings' counts side by side with Fisher's exact test; "
                        "each a setting's label or a run-name pattern, e.g. 'ravl_k10_N3_eta0.01_w64_*'")
    p.add_argument("--grid", action="store_true",
                   help="with --verdicts: only show the k = 10 sweep of RAVL's N and eta (width 64, auto alpha, "
                        "50 epochs; SAC as N = 2) as one N x eta matrix per verdict")
    p.add_argument("--findings", action="store_true",
                   help="with --verdicts: only count the README's findings over the runs under --out and say "
                        "whether each still holds (agents.study_findings)")
    p.add_argument("--pending", action="store_true",
                   help="only list the --preset study runs not yet finished under --out, in the order workers "
                        "take them")
    p.add_argument("--archive", metavar="DIR", default=None,
                   help="only copy every run's spec, metrics, history, final policy and critics (not its checkpoint) "
                        "from --out into DIR, e.g. results/gridworld (then --summarize --out DIR works there)")
    p.add_argument("--finished", action="store_true",
                   help="with --archive: only runs with all their epochs and no live worker's claim (safe beside "
                        "running study workers)")
    p.add_argument("--finished-in", metavar="DIR", default="results/gridworld",
                   help="with --preset study or --pending: runs finished in this archive (an --archive copy) "
                        "count as finished and are not trained again (default results/gridworld; 'none' "
                        "retrains them)")
    p.add_argument("--only", action="append", default=[], metavar="PATTERN",
                   help="with --preset study, --pending or --archive: only the study runs whose group or run name "
                        "matches this shell pattern (repeatable), e.g. --only alpha --only 'ravl_k10_*_ret50'")
    p.add_argument("--probe", nargs="+", metavar="RUN_DIR", default=None,
                   help="only print what each run's critic believes from the start to the goal, against the "
                        "true values (agents.gridworld_probe)")
    p.add_argument("--plot", nargs="+", metavar="RUN_DIR", default=None,
                   help="only draw figures 2-4 and results.md for these run directories (e.g. archived study "
                        "runs under results/gridworld), grouped by k and agent, into --figures")
    p.add_argument("--figures", metavar="DIR", default="runs/gridworld/plots",
                   help="where --plot writes (default runs/gridworld/plots)")
    p.set_defaults(func=reproduce.reproduce_gridworld)
    record_defaults(p, sorted({d for dests in reproduce.READS.values() for d in dests}))
