"""The table of docs/datasets.md, generated from the manifest (so the docs show measured numbers)."""

from __future__ import annotations

from .ids import DATASET_IDS, parse_dataset_id
from .manifest import load_manifest

# Transitions in the D4RL MuJoCo v2 datasets that the paper uses (Fu et al. 2020), for comparison.
D4RL_SIZES = {
    ("hopper", "random"): "1M", ("hopper", "medium"): "1M", ("hopper", "mixed"): "402k", ("hopper", "medexp"): "2M",
    ("halfcheetah", "random"): "1M", ("halfcheetah", "medium"): "1M", ("halfcheetah", "mixed"): "202k",
    ("halfcheetah", "medexp"): "2M", ("walker2d", "random"): "1M", ("walker2d", "medium"): "1M",
    ("walker2d", "mixed"): "302k", ("walker2d", "medexp"): "2M",
}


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
                     f"| {e['mean_return']:.1f} | {e['normalized_mean_return']:.1f} "
                     f"| {e['ref_min_score']:.1f} / {e['ref_max_score']:.1f} | {e['build_seconds']:.0f} s |")
    return "\n".join(lines)
