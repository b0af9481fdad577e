"""`eor datasets list | build | verify | info ID` (and the maintainer's `select-policies`, `table`)."""

from __future__ import annotations

import json
import sys
import time

from .ids import DATASET_IDS, MUJOCO_TASKS, dataset_path, dataset_root, is_built


def _ids(args_ids: list[str]) -> list[str]:
    bad = [i for i in args_ids if i not in DATASET_IDS]
    if bad:
        raise ValueError(f"unknown dataset id(s) {', '.join(bad)}; see `eor datasets list`")
    return args_ids or list(DATASET_IDS)


_STATS = ("episodes", "steps", "normalized_mean_return")


def _local_stats(path) -> dict | None:
    """The statistics a build recorded beside its checksums (None for builds older than that record; an
    unreadable record is `eor datasets verify`'s to report)."""
    from .manifest import read_build_record

    try:
        record = read_build_record(path)
    except ValueError:
        return None
    return record if record is not None and all(k in record for k in _STATS) else None


def cmd_list(args) -> int:
    from .manifest import load_manifest

    entries = load_manifest()["datasets"]
    root = dataset_root()
    print(f"dataset root: {root}")
    print("statistics: the local build's where it is built (its eor_build.json), else the manifest's; "
          "'*' = differs from the manifest")
    print(f"{'id':34s} {'built':6s} {'episodes':>8s} {'steps':>8s} {'norm. return':>12s}")
    for i in DATASET_IDS:
        e = entries.get(i, {})
        path = dataset_path(i, root)
        built = is_built(i, root)
        local = _local_stats(path) if built else None
        stats = local or e
        differs = bool(local and e) and (
            (local["episodes"], local["steps"]) != (e.get("episodes"), e.get("steps"))
            or abs(local["normalized_mean_return"] - e["normalized_mean_return"]) >= 0.05)  # shown to 0.1
        norm = f"{stats['normalized_mean_return']:.1f}" if stats else "-"
        mark = "*" if differs else ""
        print(f"{i:34s} {'yes' if built else 'no':6s} {stats.get('episodes', '-'):>8} {stats.get('steps', '-'):>8} "
              f"{norm:>12s}{mark}")
    return 0


def cmd_build(args) -> int:
    from .build import build_and_record, build_dataset, is_new_build
    from .docs_table import fmt

    failed = 0
    for i in _ids(args.ids):
        if is_built(i) and not args.force:
            print(f"{i}: already built (use --force to rebuild)")
            continue
        t0 = time.time()
        try:
            if args.update_manifest or args.add_build:
                report = build_and_record(i, force=args.force, other_build=args.add_build)
            else:
                report = build_dataset(i, force=args.force)
        except (FileNotFoundError, FileExistsError, ValueError) as err:  # the other ids are still built
            print(f"{i}: FAILED: {err}", file=sys.stderr)
            failed += 1
            continue
        match = {None: "no manifest entry", True: "matches manifest", False: "DIFFERS FROM MANIFEST"}
        recording = args.update_manifest or args.add_build
        status = "manifest updated" if recording else match[report.matches_manifest]
        if args.add_build:
            status = "recorded as another build" if is_new_build(report) else "already in the manifest"
        elif report.manifest_note:
            status += f" ({report.manifest_note})"
        print(f"{i}: {report.episodes} episodes, {report.steps} steps, mean return {fmt(report.mean_return)} "
              f"(normalized {report.normalized_mean_return:.1f}), {report.size_bytes / 1e6:.1f} MB, "
              f"{time.time() - t0:.0f}s, {status}")
        failed += report.matches_manifest is False and not recording
    return 1 if failed else 0


def cmd_verify(args) -> int:
    from .manifest import load_manifest, verify_dataset

    manifest = load_manifest()
    ids = _ids(args.ids)
    if not args.ids:  # by default, every dataset that is built
        ids = [i for i in ids if is_built(i)]
        if not ids:
            print(f"no datasets built under {dataset_root()}")
            return 0
    results = [verify_dataset(i, manifest=manifest) for i in ids]
    for r in results:
        print(r)
    return 0 if all(r.ok for r in results) else 1


def cmd_info(args) -> int:
    import numpy as np

    from .transitions import load_transitions, open_dataset

    ds = open_dataset(args.id)
    meta = ds.storage.metadata
    t = load_transitions(args.id)
    ends = np.flatnonzero(t["terminals"] | t["timeouts"])
    returns = np.array([r.sum() for r in np.split(t["rewards"], ends[:-1] + 1)])
    lo, hi = meta["ref_min_score"], meta["ref_max_score"]
    print(f"{args.id}  ({dataset_path(args.id)})")
    print(f"  {meta.get('description', '')}")
    eval_env = json.loads(meta["eval_env_spec"])["id"] if "eval_env_spec" in meta else "-"
    print(f"  algorithm: {meta.get('algorithm_name')}   eval env: {eval_env}")
    print(f"  size: {meta['dataset_size']} MB   episodes: {meta['total_episodes']}   steps: {meta['total_steps']}")
    print(f"  return: mean {returns.mean():.2f}  std {returns.std():.2f}  min {returns.min():.2f}  "
          f"max {returns.max():.2f}")
    print(f"  ref_min_score {lo:.3f}   ref_max_score {hi:.3f}   "
          f"normalized mean return {100 * (returns.mean() - lo) / (hi - lo):.1f}")
    print(f"  terminations: {int(t['terminals'].sum())}   truncations: {int(t['timeouts'].sum())}   "
          f"keys: {', '.join(sorted(t))}")
    return 0


def cmd_select(args) -> int:
    from .reference import select_policies

    bad = [t for t in args.tasks if t not in MUJOCO_TASKS]
    if bad:
        raise ValueError(f"unknown task(s) {bad}; expected some of {list(MUJOCO_TASKS)}")
    for task in args.tasks or list(MUJOCO_TASKS):
        select_policies(task)
    return 0


def cmd_table(args) -> int:
    from .docs_table import markdown_table, policy_table

    print(markdown_table())
    print()
    print(policy_table())
    return 0


def add_parser(subparsers, command: str) -> None:
    p = subparsers.add_parser(command, help="build, verify and inspect eor's Minari datasets",
                              description="eor's offline datasets (Minari format). Root: $MINARI_DATASETS_PATH, "
                                          "else <project>/datasets.")
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.add_parser("list", help="every dataset id, whether it is built, and its statistics (the local "
                               "build's, else the manifest's)").set_defaults(func=cmd_list)
    b = sub.add_parser("build", help="build datasets from their shipped recipes (default: all)")
    b.add_argument("ids", nargs="*")
    b.add_argument("--force", action="store_true", help="rebuild datasets that are already built")
    b.add_argument("--update-manifest", action="store_true", help="(maintainers) record checksums and statistics")
    b.add_argument("--add-build", action="store_true",
                   help="(maintainers) keep each entry and add this machine's build as another CPU's build of it")
    b.set_defaults(func=cmd_build)
    v = sub.add_parser("verify", help="check built datasets against the manifest's checksums")
    v.add_argument("ids", nargs="*")
    v.set_defaults(func=cmd_verify)
    i = sub.add_parser("info", help="size, episodes, returns and reference scores of a built dataset")
    i.add_argument("id")
    i.set_defaults(func=cmd_info)
    s = sub.add_parser("select-policies", help="(maintainers) evaluate checkpoints, pick medium/expert, ref scores")
    s.add_argument("tasks", nargs="*", help=f"some of {', '.join(MUJOCO_TASKS)} (default: all)")
    s.set_defaults(func=cmd_select)
    sub.add_parser("table", help="(maintainers) the markdown table of docs/datasets.md").set_defaults(func=cmd_table)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
