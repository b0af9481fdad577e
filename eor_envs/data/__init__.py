"""eor's offline datasets: ids, the dataset root, recipes, deterministic builds, checksums, loading.

    from eor_envs.data import load_transitions
    batch = load_transitions("eor/hopper/medium-v0")   # after `eor datasets build eor/hopper/medium-v0`

Importing this package sets `MINARI_DATASETS_PATH` to `<project>/datasets` when it is unset, so that
plain `minari.load_dataset("eor/hopper/medium-v0")` finds the built datasets offline too.
"""

from __future__ import annotations

import os

from .ids import (
    DATASET_IDS,
    GRIDWORLD_IDS,
    MUJOCO_IDS,
    MUJOCO_TASKS,
    collection_env_id,
    dataset_path,
    dataset_root,
    parse_dataset_id,
    shipped_dir,
)
from .transitions import episodes_to_transitions, load_transitions, open_dataset

# So that `minari.load_dataset("eor/...")` finds eor's datasets. This redirects Minari from ~/.minari/datasets for
# the whole process (any eor module that reads datasets imports this package): set MINARI_DATASETS_PATH yourself
# to keep your own root (`eor datasets build` writes eor's datasets there). Empty counts as unset, as in
# `dataset_root`, where Minari itself would fail on "".
if not os.environ.get("MINARI_DATASETS_PATH"):
    os.environ["MINARI_DATASETS_PATH"] = str(shipped_dir())

__all__ = [
    "DATASET_IDS", "GRIDWORLD_IDS", "MUJOCO_IDS", "MUJOCO_TASKS", "collection_env_id", "dataset_path",
    "dataset_root", "parse_dataset_id", "shipped_dir", "episodes_to_transitions", "load_transitions",
    "open_dataset",
]
