"""`load_transitions`: THE way eor code reads a dataset, as flat D4RL-style transition arrays.

Reading a Minari HDF5 file costs a few milliseconds per episode (h5py object overhead), which is
slow for sets of thousands of short episodes. The flat arrays are therefore cached in
`<root>/eor/.cache/<id>.npz` (hidden from Minari, git-ignored), written by the build and keyed by the
SHA-256 of the dataset's `main_data.hdf5`: a cache that does not match the current file is ignored
and rewritten, so it can never serve stale or tampered data.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from .ids import NAMESPACE, dataset_path, dataset_root, is_built
from .manifest import MAIN_FILE, file_sha256

CACHE_DIR = ".cache"


def open_dataset(dataset_id: str, root: str | Path | None = None):
    """The built dataset as a `minari.MinariDataset`, read from `root` (default :func:`dataset_root`)."""
    import minari

    path = dataset_path(dataset_id, None if root is None else Path(root))
    if not is_built(dataset_id, None if root is None else Path(root)):
        raise FileNotFoundError(f"dataset {dataset_id} is not built at {path}; run `eor datasets build {dataset_id}`")
    try:
        return minari.MinariDataset(path / "data")
    except Exception as err:  # noqa: BLE001 (h5py, json and Minari each raise their own kinds on a damaged file)
        raise unreadable(dataset_id, path, err) from err


def unreadable(dataset_id: str, path: Path, err: Exception) -> ValueError:
    """The error for a built dataset whose files cannot be read, saying which commands find and fix it."""
    return ValueError(f"dataset {dataset_id} at {path} cannot be read ({type(err).__name__}: {err}); "
                      f"`eor datasets verify {dataset_id}` names the damaged file, and "
                      f"`eor datasets build --force {dataset_id}` rebuilds it")


def episodes_to_transitions(episodes) -> dict[str, np.ndarray]:
    """Flatten Minari episodes (observations [T+1], actions [T], ..., infos [T+1]) into transitions.

    Keys: observations, actions, rewards, next_observations, terminals, timeouts, and for every
    per-observation info array X (qpos, qvel for MuJoCo) both X and next_X.
    """
    parts: dict[str, list] = {}

    def put(key, val):
        parts.setdefault(key, []).append(val)

    for ep in episodes:
        obs = np.asarray(ep.observations)
        put("observations", obs[:-1])
        put("next_observations", obs[1:])
        put("actions", np.asarray(ep.actions))
        put("rewards", np.asarray(ep.rewards, dtype=np.float64))
        put("terminals", np.asarray(ep.terminations, dtype=bool))
        put("timeouts", np.asarray(ep.truncations, dtype=bool))
        for key, val in (ep.infos or {}).items():
            val = np.asarray(val)
            if len(val) == len(obs):  # per-observation infos: state at s and at s'
                put(key, val[:-1])
                put(f"next_{key}", val[1:])
    if not parts:
        raise ValueError("no episodes to flatten")
    return {k: np.concatenate(v) for k, v in parts.items()}


def cache_path(dataset_id: str, root: Path) -> Path:
    return Path(root) / NAMESPACE / CACHE_DIR / (dataset_id.replace("/", "__") + ".npz")


def write_cache(dataset_id: str, root: Path, transitions: dict[str, np.ndarray], source_sha256: str) -> Path:
    """Save flat transitions for `dataset_id`, tagged with the sha256 of the file they came from."""
    path = cache_path(dataset_id, root)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # a file object: np.savez adds no ".npz"
        np.savez(f, __source_sha256__=np.array(source_sha256), **transitions)
    return path


def _read_cache(path: Path, source_sha256: str) -> dict[str, np.ndarray] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["__source_sha256__"]) != source_sha256:
                return None
            return {k: z[k] for k in z.files if k != "__source_sha256__"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # a damaged cache is just rebuilt
        return None


def load_transitions(dataset_id: str, root: str | Path | None = None, cache: bool = True) -> dict[str, np.ndarray]:
    """All transitions of a built dataset, flattened over episodes in order.

    Returns observations [N, obs_dim], actions [N, act_dim], rewards [N], next_observations,
    terminals [N] bool (Gymnasium `terminated`), timeouts [N] bool (`truncated`), and for MuJoCo sets
    qpos [N, nq], qvel [N, nv], next_qpos, next_qvel: the full simulator state at s and s' (root x included),
    which is what an oracle env resets to. The grid world's state is its observation (no extra keys).
    """
    root = Path(root) if root is not None else dataset_root()
    dataset = open_dataset(dataset_id, root)

    def read() -> dict[str, np.ndarray]:
        try:
            return episodes_to_transitions(dataset.iterate_episodes())
        except (OSError, KeyError, ValueError) as err:  # h5py opens main_data.hdf5 only here
            raise unreadable(dataset_id, dataset_path(dataset_id, root), err) from err

    if not cache:
        return read()
    sha = file_sha256(dataset_path(dataset_id, root) / MAIN_FILE)
    cached = _read_cache(cache_path(dataset_id, root), sha)
    if cached is not None:
        return cached
    transitions = read()
    write_cache(dataset_id, root, transitions, sha)
    return transitions
