"""Dataset ids of eor and where datasets live.

Ids follow Minari's `namespace/env_name/dataset_name-vN` syntax:
`eor/gridworld/{random,noisy-optimal}-v0` and `eor/{hopper,halfcheetah,walker2d}/{random,medium,mixed,medexp}-v0`
("mixed" is the RAVL paper's name for D4RL's medium-replay).

Two places matter:
  * :func:`dataset_root` — where built datasets are read and written: `$MINARI_DATASETS_PATH` when set
    (Minari's own variable, so `minari.load_dataset` finds them too), else `<project>/datasets`.
  * :func:`shipped_dir` — `<project>/datasets`, always: the committed recipes' inputs (policy weights,
    reference scores) and the manifest of checksums. Built data below `datasets/eor/` is git-ignored.
"""

from __future__ import annotations

import os
from pathlib import Path

# task name -> the Gymnasium id the data is collected in (and evaluated on).
MUJOCO_TASKS: dict[str, str] = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}
MUJOCO_KINDS: tuple[str, ...] = ("random", "medium", "mixed", "medexp")
GRIDWORLD_KINDS: tuple[str, ...] = ("random", "noisy-optimal")
GRIDWORLD_ENV_ID = "eor/GridWorld-v0"
NAMESPACE = "eor"
VERSION = "v0"

GRIDWORLD_IDS: tuple[str, ...] = tuple(f"{NAMESPACE}/gridworld/{k}-{VERSION}" for k in GRIDWORLD_KINDS)
MUJOCO_IDS: tuple[str, ...] = tuple(f"{NAMESPACE}/{t}/{k}-{VERSION}" for t in MUJOCO_TASKS for k in MUJOCO_KINDS)
DATASET_IDS: tuple[str, ...] = GRIDWORLD_IDS + MUJOCO_IDS


def project_root() -> Path:
    """The checkout holding `datasets/` (this package is installed editable from it)."""
    return Path(__file__).resolve().parents[2]


def shipped_dir() -> Path:
    """`<project>/datasets`: policy weights, reference scores and the manifest (independent of the env var)."""
    return project_root() / "datasets"


def recipes_dir() -> Path:
    """`shipped_dir()` where it holds the recipes (manifest, policies), else a clear error: they live in the
    checkout, which a non-editable `pip install .` leaves behind (its `shipped_dir()` is in site-packages)."""
    path = shipped_dir()
    if not (path / "manifest.json").is_file():
        raise FileNotFoundError(f"no dataset recipes at {path} (manifest.json, policies/): eor's dataset commands "
                                "run from a checkout installed editable (`pip install -e .`, as `make` does)")
    return path


def dataset_root() -> Path:
    """Root that built datasets are read from and written to: `$MINARI_DATASETS_PATH` (unset or empty:
    `<project>/datasets`); NotADirectoryError naming the variable when it points at something else."""
    env = os.environ.get("MINARI_DATASETS_PATH")
    root = Path(env) if env else shipped_dir()
    if root.exists() and not root.is_dir():
        raise NotADirectoryError(f"MINARI_DATASETS_PATH={env} is not a directory: point it at a dataset root "
                                 "(a directory, created if missing) or unset it for eor's own")
    return root


def parse_dataset_id(dataset_id: str) -> tuple[str, str]:
    """`"eor/hopper/medium-v0"` -> `("hopper", "medium")`; ValueError naming the known ids otherwise."""
    if dataset_id not in DATASET_IDS:
        raise ValueError(f"unknown eor dataset id {dataset_id!r}; known ids: {', '.join(DATASET_IDS)}")
    _, env_name, rest = dataset_id.split("/")
    return env_name, rest[: -len(f"-{VERSION}")]


def collection_env_id(dataset_id: str) -> str:
    """The Gymnasium id a dataset was collected in, which is also its evaluation env ("Hopper-v5", ...)."""
    env_name, _ = parse_dataset_id(dataset_id)
    return GRIDWORLD_ENV_ID if env_name == "gridworld" else MUJOCO_TASKS[env_name]


def dataset_path(dataset_id: str, root: Path | None = None) -> Path:
    """Directory of a built dataset (Minari layout: `<root>/<id>/data/{main_data.hdf5,metadata.json}`)."""
    parse_dataset_id(dataset_id)
    return Path(root if root is not None else dataset_root()) / dataset_id


def is_built(dataset_id: str, root: Path | None = None) -> bool:
    """Whether `dataset_id` is built under `root`: its `data/` directory is there (a folder without it, e.g. left
    by hand, is not a build). The one test every command uses."""
    return (dataset_path(dataset_id, root) / "data").is_dir()
