"""The table of docs/datasets.md, generated from the manifest (so the docs show measured numbers)."""

from __future__ import annotations

from ..atomic import read_json
from .ids import DATASET_IDS, MUJOCO_TASKS, parse_dataset_id
from .manifest import load_manifest
from .reference import policies_dir

# Transitions in the D4RL MuJoCo v2 datasets that the paper uses (Fu et al. 2020), for comparison.
D4RL_SIZES = {
    ("hopper", "random"): "1M", ("hopper", "medium"): "1M", ("hopper", "mixed"): "402k", ("hopper", "medexp"): "2M",
    ("halfcheetah", "random"): "1M", ("halfcheetah", "medium"): "1M", ("halfcheetah", "mixed"): "202k",
    ("halfcheetah", "medexp"): "2M", ("walker2d", "random"): "1M", ("walker2d", "medium"): "1M",
    ("walker2d", "mixed"): "302k", ("walker2d", "medexp"): "2M",
}


def fmt(x: float) -> str:
    """Returns near 0 (the grid world's random policy) keep their digits; others get one decimal."""
    return f"{x:.1f}" if abs(x) >= 10 else f"{x:.3g}"


def markdown_table() -> str:
    entries = load_manifest()["datasets"]
    lines = ["| dataset | transitions | D4RL size | episodes | size on disk | mean return | normalized mean return "
             "| ref min / max | build time |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for i in DATASET_IDS:
        e = entries.get(i)
        d4rl = D4RL_SIZES.get(parse_dataset_id(i), "-")
        if e is None:
            lines.append(f"| `{i}` | not built | {d4rl} | | | | | | |")
            continue
        lines.append(f"| `{i}` | {e['steps']:,} | {d4rl} | {e['episodes']:,} | {e['size_bytes'] / 1e6:.0f} MB "
                     f"| {fmt(e['mean_return'])} | {fmt(e['normalized_mean_return'])} "
                     f"| {fmt(e['ref_min_score'])} / {fmt(e['ref_max_score'])} | {e['build_seconds']:.0f} s |")
    return "\n".join(lines)


def policy_table() -> str:
    """Deterministic evaluation return of every shipped SAC checkpoint (from selection.json)."""

    lines = ["| task | env steps | return (mean +- s.e.) | role |", "|---|---:|---:|---|"]
    for task in MUJOCO_TASKS:
        path = policies_dir(task) / "selection.json"
        if not path.is_file():
            lines.append(f"| {task} | not selected yet | | |")
            continue
        sel = read_json(path)
        for c in sel["checkpoints"]:
            role = ("expert" if c["step"] == sel["expert"]["step"] else
                    "medium" if c["step"] == sel["medium"]["step"] else
                    "warm-up (random actions)" if c["random_actions"] else "")
            lines.append(f"| {task} | {c['step']:,} | {c['return']:.1f} +- {c['stderr']:.1f} "
                         f"({sel['checkpoint_episodes']} ep.) | {role} |")
        lines.append(f"| {task} | random policy | {sel['ref_min_score']:.1f} +- {sel['ref_min_stderr']:.1f} "
                     f"({sel['reference_episodes']} ep.) | ref_min_score |")
        lines.append(f"| {task} | {sel['expert']['step']:,} | {sel['ref_max_score']:.1f} +- "
                     f"{sel['ref_max_stderr']:.1f} ({sel['reference_episodes']} ep.) | ref_max_score (expert) |")
    return "\n".join(lines)
