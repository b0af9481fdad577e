"""`eor model train|eval`: train a dynamics ensemble on a dataset; report its quality against the oracle.

    eor model train --dataset eor/hopper/medium-v0            # -> eor_envs/learned/models/hopper/medium-v0.pt
    eor model train --all --half                              # every MuJoCo dataset without a shipped model
    eor model eval  --dataset eor/hopper/medium-v0 --starts 1000

Training resumes from its checkpoint when a run was interrupted (same dataset and settings): by
default `<project>/runs/model-checkpoints/<task>-<name>-v0.ckpt` (git-ignored) for shipped models,
`<out>.ckpt` with `--out`.
"""

from __future__ import annotations

import argparse
import os

from ..atomic import check_output_path


def add_parser(subparsers, command: str) -> None:
    from ..cli import count, seed  # (eor_envs.cli imports this module when it builds its parser)

    p = subparsers.add_parser(command, help="learned dynamics models: train, eval",
                              description="Train a dynamics ensemble on a dataset, or evaluate one against the oracle.")
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    t = sub.add_parser("train", help="train an ensemble on a dataset (resumable)")
    what = t.add_mutually_exclusive_group(required=True)
    what.add_argument("--dataset", nargs="+", help="dataset id(s), e.g. eor/hopper/medium-v0 (trained in turn)")
    what.add_argument("--all", action="store_true",
                      help="every MuJoCo dataset id whose shipped model file does not exist yet")
    t.add_argument("--out", help="model file, with one --dataset (default: the dataset's shipped location)")
    t.add_argument("--checkpoint", help="resumable training state, deleted once the model is saved (default: "
                   "runs/model-checkpoints/<task>-<name>-v0.ckpt, or <out>.ckpt with --out)")
    t.add_argument("--max-epochs", type=count(), default=None, help="cap on epochs (default: early stopping only)")
    t.add_argument("--members", type=count(), default=7)
    t.add_argument("--elites", type=count(), default=5)
    t.add_argument("--hidden", type=count(), nargs="+", default=[200, 200, 200, 200])
    t.add_argument("--batch-size", type=count(), default=256)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--seed", type=seed(), default=0)
    t.add_argument("--threads", type=count(), default=1, help="torch threads (default 1)")
    t.add_argument("--half", action="store_true", help="store the weights as float16 (half the file size)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser("eval", help="per-horizon error and per-step reward vs the oracle (table 3)")
    e.add_argument("--dataset", help="dataset id (default: the one the model was trained on)")
    e.add_argument("--model", help="model file (default: the dataset's shipped model)")
    e.add_argument("--starts", type=count(), default=1000, help="number of start states")
    e.add_argument("--horizons", type=count(), nargs="+", default=[1, 5, 10])
    e.add_argument("--actions", choices=("dataset", "random", "policy"), default="dataset",
                   help="dataset: the data's next actions; random: uniform; policy: a trained actor in closed "
                        "loop (default: the task's shipped expert; see --policy)")
    e.add_argument("--policy", help="actor file for --actions policy (the datasets/policies format)")
    e.add_argument("--deterministic", action="store_true", help="use the elites' mean prediction")
    e.add_argument("--seed", type=seed(), default=0)
    e.add_argument("--json", help="also write the report as JSON to this file")
    e.set_defaults(func=_eval)


def _train(args: argparse.Namespace) -> int:
    import torch

    from ..data.ids import MUJOCO_IDS
    from .env import shipped_model_path

    torch.set_num_threads(args.threads)
    if args.all:
        ids = [i for i in MUJOCO_IDS if not shipped_model_path(i).exists()]
    else:
        ids = list(args.dataset)
        if other := [i for i in ids if i not in MUJOCO_IDS]:
            raise ValueError(f"{', '.join(other)}: not a MuJoCo dataset id (the models are of MuJoCo dynamics; "
                             f"ids: {', '.join(MUJOCO_IDS)})")
    if (args.out or args.checkpoint) and len(ids) != 1:
        raise SystemExit("--out and --checkpoint need exactly one --dataset")
    check_output_path(args.out, "--out")  # before the training, which would fail only at its final write
    check_output_path(args.checkpoint, "--checkpoint")
    for dataset_id in ids:
        out = args.out or str(shipped_model_path(dataset_id))
        _train_one(args, dataset_id, out, args.checkpoint or _default_checkpoint(dataset_id, args.out))
    return 0


def _default_checkpoint(dataset_id: str, out: str | None) -> str:
    """Beside --out; for shipped models under runs/ (git-ignored), not in the package's models/ folder."""
    if out:
        return out + ".ckpt"
    from ..data.ids import project_root
    name = dataset_id.split("/", 1)[1].replace("/", "-")  # eor/hopper/medium-v0 -> hopper-medium-v0
    return str(project_root() / "runs" / "model-checkpoints" / f"{name}.ckpt")


def _train_one(args: argparse.Namespace, dataset_id: str, out: str, ckpt: str) -> None:
    import torch

    from .datasets import load_transitions, transitions_checksum, transitions_content
    from .model_file import save_model
    from .training import TrainConfig, train_ensemble

    config = TrainConfig(num_members=args.members, num_elites=args.elites, hidden=tuple(args.hidden),
                         weight_decays=_weight_decays(len(args.hidden)), lr=args.lr, batch_size=args.batch_size,
                         max_epochs=args.max_epochs, seed=args.seed)
    transitions = load_transitions(dataset_id)
    checksum = transitions_checksum(transitions)
    if os.path.exists(ckpt):
        print(f"resuming from {ckpt}")
    result = train_ensemble(transitions, config, checkpoint_path=ckpt, progress=not args.no_progress,
                            identity={"dataset_id": dataset_id, "dataset_checksum": checksum}, keep_checkpoint=True)
    early = bool(result.history) and result.history[-1]["since_update"] >= config.patience
    info = {"epochs": len(result.history), "stopped_by": "early stopping" if early else "max epochs",
            "holdout_mse": result.holdout_mse.tolist(),
            "holdout_nll": result.holdout_nll.tolist(), "initial_holdout_nll": result.initial_holdout_nll.tolist(),
            "elites": result.model.elites.tolist(), "train_config": config.to_dict(),
            "num_transitions": len(transitions["observations"]), "torch_version": str(torch.__version__)}
    save_model(out, result.model, dataset_id, checksum, info,
               weight_dtype=torch.float16 if args.half else torch.float32,
               dataset_content=transitions_content(transitions))
    if os.path.exists(ckpt):
        os.remove(ckpt)  # only now: a save that failed leaves the finished training resumable
    print(f"{dataset_id}: saved {out} ({os.path.getsize(out) / 1e6:.2f} MB): "
          f"{info['epochs']} epochs ({info['stopped_by']}), "
          f"elites {info['elites']}, held-out MSE {[round(x, 5) for x in info['holdout_mse']]}, "
          f"{result.samples_per_s:.0f} samples/s")


def _weight_decays(num_hidden: int) -> tuple[float, ...]:
    """The MBPO decays (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4) for 4 hidden layers; otherwise the
    same range spread over the layers (the output layer always gets 1e-4)."""
    standard = (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4)
    if num_hidden == 4:
        return standard
    hidden = [2.5e-5 + (7.5e-5 - 2.5e-5) * i / max(num_hidden - 1, 1) for i in range(num_hidden)]
    return (*hidden, 1e-4)


def _eval(args: argparse.Namespace) -> int:
    import torch

    from .quality import evaluate_model

    torch.set_num_threads(1)
    if args.model is None and args.dataset is None:
        raise SystemExit("give --dataset (uses its shipped model) or --model")
    check_output_path(args.json, "--json")
    report = evaluate_model(args.model, dataset_id=args.dataset, num_starts=args.starts,
                            horizons=tuple(args.horizons), actions=args.actions, seed=args.seed,
                            deterministic=args.deterministic, policy_path=args.policy)
    print(report.format())
    if args.json:
        from dataclasses import asdict

        from ..atomic import atomic_write_json
        atomic_write_json(args.json, asdict(report))
    return 0
