"""`eor train ALGO --dataset ID`: train a reference offline agent on an eor MuJoCo dataset.

Algorithms (see `agents.offline` for their defaults): ravl, mopo, mbpo, oracle (true dynamics),
edac, sac-n, bc. The dataset must be built (`eor datasets build ID`); the learned-model algorithms
use the dataset's shipped model (`eor_envs/learned/models/`) unless --model-path is given.
Each seed trains into `<out>/<run name>/` and resumes from its checkpoint; `policy.pt` there is
what `eor evaluate --policy` and `eor submit` take. Table 6's 3,000 epochs are a GPU-day per run:
the default here is 50 epochs of 1,000 updates; state your budget with every result.

Example: `eor train bc --dataset eor/hopper/medium-v0 --seeds 0 1 2 --epochs 10`
`eor train --probe RUN_DIR` compares a run's critic with the true values of its policy, rolled out
in the true simulator from dataset states (the edge-of-reach overestimation, measured); training
does the same at every evaluation. `eor train --plot RUN_DIR ... --figure F.png` draws runs side by side.
`eor train --archive RUN_DIR ...` keeps finished runs in results/offline/ (their final probe and a 100-episode
evaluation measured then), and `eor train --summarize` prints that archive as one table (agents.offline_archive).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from eor_envs.cli import count, directory, nonnegative, record_defaults, refuse_unused, seed

# `--corl` of `eor train` and `eor reproduce gridworld` (agents.sac.corl_options)
CORL_HELP = ("CORL's EDAC details (the paper's base, appendix D): an update runs alpha -> actor -> critic instead of "
             "SAC's critic -> actor -> alpha, hidden biases start at 0.1 and the actor's heads near 0 "
             "(SACConfig(update_order='alpha-first', corl_init=True)); runs are tagged _corl")

# The flags each action of `eor train` reads: one given to an action that does not read it is refused.
TRAINING = ("seeds", "epochs", "updates", "rollouts", "k", "real_ratio", "critics", "eta", "manual_grad", "corl",
            "penalty_coef", "model_path", "eval_every", "eval_episodes", "out", "device", "threads", "no_resume",
            "probe_starts")
READS = {"--probe": ("probe_starts", "json"), "--plot": ("figure",),
         "--archive": ("archive_dir", "probe_starts", "eval_episodes"), "--summarize": ("archive_dir", "findings"),
         "training": TRAINING}


def add_parser(subparsers, command: str) -> None:
    from .offline import ALGOS

    p = subparsers.add_parser(command, help="train a reference offline agent on an eor MuJoCo dataset",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("algo", nargs="?", choices=ALGOS)
    p.add_argument("--dataset", help="an eor MuJoCo dataset id, e.g. eor/hopper/medium-v0")
    p.add_argument("--seeds", type=seed(), nargs="+", default=[0], help="seed numbers, one run each (default: 0)")
    p.add_argument("--epochs", type=count(), default=50, help="default: %(default)s")
    p.add_argument("--updates", type=count(), default=1000, help="gradient updates per epoch (default: %(default)s)")
    p.add_argument("--rollouts", type=count(), default=None,
                   help="rollouts per epoch (model-based algorithms; default 50,000, table 6)")
    p.add_argument("--k", type=count(), default=None, help="rollout length (default: the algorithm's)")
    p.add_argument("--real-ratio", type=float, default=None, help="share of each batch from the dataset")
    p.add_argument("--critics", type=count(1), default=None, help="critic ensemble size N")
    p.add_argument("--eta", type=nonnegative, default=None, help="EDAC diversity weight")
    p.add_argument("--manual-grad", action="store_true",
                   help="hand-derived critic and actor gradients: the same losses, ~1.4-1.5x faster updates at N = 10 "
                        "(agents/common/critic_grads.py; equal to autograd's to rounding, not bit for bit)")
    p.add_argument("--corl", action="store_true", help=CORL_HELP)
    p.add_argument("--penalty-coef", type=nonnegative, default=None, help="MOPO's lambda (mopo only)")
    p.add_argument("--model-path", default=None, help="a learned model file instead of the shipped one")
    p.add_argument("--eval-every", type=count(), default=5, help="evaluate on the real env every this many epochs")
    p.add_argument("--eval-episodes", type=count(), default=None,
                   help="episodes per evaluation (default 10 while training, 100 with --archive)")
    p.add_argument("--out", type=directory, default="runs/offline", help="default: %(default)s")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=count(), default=1, help="torch CPU threads")
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--probe", nargs="+", metavar="RUN_DIR",
                   help="only compare each run's critic with the true values of its policy (agents.offline_probe)")
    p.add_argument("--probe-starts", type=count(0), default=None,
                   help="dataset states the probe starts from (default 1000 with --probe; while training, "
                        "200 at every evaluation; 0: no probe)")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="with --probe: also write every run's probe (standard errors included) to FILE")
    p.add_argument("--plot", nargs="+", metavar="RUN_DIR",
                   help="only draw these runs' score and critic-vs-true-value curves into --figure")
    p.add_argument("--figure", default="runs/offline/compare.png", help="where --plot writes its PNG")
    p.add_argument("--archive", nargs="+", metavar="RUN_DIR",
                   help="only copy these finished runs into --archive-dir, with their final probe (--probe-starts, "
                        "default 1000) and an evaluation (--eval-episodes, default 100) measured now")
    p.add_argument("--archive-dir", default="results/offline", help="where --archive writes and --summarize reads")
    p.add_argument("--summarize", action="store_true", help="only print the runs in --archive-dir as one table")
    p.add_argument("--findings", action="store_true",
                   help="with --summarize: the README's MuJoCo findings checked over the archive "
                        "(agents.offline_findings)")
    p.set_defaults(func=_run)
    record_defaults(p, sorted({d for dests in READS.values() for d in dests}))


def _probe(args) -> int:
    from eor_envs.atomic import atomic_write_json, check_output_path

    from .offline_probe import format_probe, probe_run

    if args.probe_starts == 0:
        raise SystemExit("--probe: needs --probe-starts >= 1 (0 turns the probe off while training)")
    check_output_path(args.json, "--json")  # before the probes (minutes each), not at the write after them
    probes = []
    for run_dir in args.probe:
        try:
            probes.append(probe_run(run_dir, starts=1000 if args.probe_starts is None else args.probe_starts))
        except (ValueError, FileNotFoundError) as err:
            raise SystemExit(f"--probe: {err}") from None
        print(format_probe(probes[-1]), flush=True)
    if args.json:  # written only when every run was probed: no half-filled file
        atomic_write_json(args.json, probes, indent=1)
    return 0


def _archive(args) -> int:
    from .offline_archive import archive_offline, offline_table

    if args.summarize:
        if not Path(args.archive_dir).is_dir():
            raise SystemExit(f"--summarize: no archive at {args.archive_dir} under {Path.cwd()} (run from the root of "
                             "the eor checkout, where results/offline/ is, or pass --archive-dir DIR)")
        if args.findings:
            from .offline_findings import findings_table
            print(findings_table(args.archive_dir), end="")
        else:
            print(offline_table(args.archive_dir), end="")
        return 0
    if args.probe_starts == 0:
        raise SystemExit("--archive: needs --probe-starts >= 1 (the archived probe.json is measured with them)")
    try:
        done = archive_offline(args.archive, args.archive_dir, probe_starts=args.probe_starts or 1000,
                               episodes=args.eval_episodes or 100)
    except (ValueError, FileNotFoundError) as err:
        raise SystemExit(f"--archive: {err}") from None
    for d in done:
        print(f"archived {d}")
    return 0


def check_flags(args) -> None:
    """SystemExit naming a flag the chosen action does not read, or two actions at once (before any work)."""
    if args.findings and not args.summarize:
        raise SystemExit("--findings goes with --summarize")
    if args.json and not args.probe:
        raise SystemExit("--json goes with --probe (it writes the probes)")
    views = [flag for flag, on in (("--probe", args.probe), ("--plot", args.plot), ("--archive", args.archive),
                                   ("--summarize", args.summarize)) if on]
    if len(views) > 1:
        raise SystemExit(f"{' and '.join(views)} are separate commands: give one")
    if views and (args.algo or args.dataset):
        given = " and ".join(x for x, on in (("an algorithm", args.algo), ("--dataset", args.dataset)) if on)
        raise SystemExit(f"{views[0]} is a command of its own (it trains nothing): {given} would be ignored")
    refuse_unused(args, views[0] if views else "training an agent", READS[views[0] if views else "training"])


def _run(args) -> int:
    from .offline import OfflineSpec, final_scores, train_offline

    check_flags(args)
    if args.probe:
        return _probe(args)
    if args.archive or args.summarize:
        return _archive(args)
    if args.plot:
        from eor_envs.atomic import check_output_path

        from .offline_plots import plot_runs, probe_table
        check_output_path(args.figure, "--figure")  # (a path under a file: named, not a FileExistsError)
        try:
            print(f"wrote {plot_runs(args.plot, args.figure)}")
            for run_dir in args.plot:
                print(f"\n{run_dir}:\n{probe_table(run_dir)}")
        except FileNotFoundError as err:
            raise SystemExit(f"--plot: {err}") from None
        return 0
    if args.algo is None or args.dataset is None:
        raise SystemExit("give an algorithm and --dataset (or --probe RUN_DIR)")
    if len(set(args.seeds)) != len(args.seeds):
        raise SystemExit(f"--seeds names a seed twice ({' '.join(map(str, args.seeds))}): one run dir each")
    try:
        specs = [OfflineSpec(algo=args.algo, dataset_id=args.dataset, seed=s, epochs=args.epochs,
                             updates_per_epoch=args.updates, rollout_length=args.k,
                             **({} if args.rollouts is None else {"num_rollouts": args.rollouts}),
                             real_ratio=args.real_ratio, num_critics=args.critics, eta=args.eta,
                             penalty_coef=args.penalty_coef, model_path=args.model_path,
                             manual_grad=args.manual_grad, corl=args.corl,
                             eval_every=args.eval_every,
                             eval_episodes=10 if args.eval_episodes is None else args.eval_episodes,
                             **({} if args.probe_starts is None else {"probe_starts": args.probe_starts}))
                 for s in args.seeds]
    except ValueError as err:
        raise SystemExit(str(err).replace("num_rollouts not applicable", "--rollouts not applicable")) from None
    if args.rollouts is not None and specs[0].hyperparameters()["dynamics"] == "none":  # given at its default too
        raise SystemExit(f"{args.algo} is model-free (no rollouts): --rollouts not applicable")
    hp = ", ".join(f"{k} {v}" for k, v in specs[0].hyperparameters().items() if v is not None)
    print(f"eor train {args.algo} on {args.dataset} ({hp}): {args.epochs} epochs x "
          f"{args.updates} updates, seeds {args.seeds}, into {args.out}/")
    dirs = []
    for spec in specs:
        try:
            run_dir = train_offline(spec, args.out, device=args.device, resume=not args.no_resume,
                                    threads=args.threads, show_progress=True)
        except (ValueError, FileNotFoundError) as err:
            raise SystemExit(str(err)) from None
        scores = final_scores(run_dir)
        print(f"{run_dir}: final normalized score {scores[-1]:.1f} ({spec.eval_episodes} episodes)")
        dirs.append(run_dir)
    policies = " ".join(f"--policy {d}/policy.pt" for d in dirs)
    print(f"evaluate: eor evaluate {policies} --dataset {args.dataset} --seeds {' '.join(map(str, args.seeds))}")
    return 0
