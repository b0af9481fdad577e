"""How the learned-model code reads a dataset: transitions and a checksum that identifies them.

`eor_envs.data.load_transitions(dataset_id)` is THE reader of eor datasets; this module only falls
back to reading the Minari layout itself when that function is not available, so the models can be
trained and tested on datasets built by hand (`minari.create_dataset_from_buffers`).

The checksum is computed from the loaded arrays the model is trained on (not from files), so it
identifies exactly the data a model saw, whatever the storage format. The content fingerprint
(`eor_envs.fingerprint`) identifies the same data up to CPU-dependent float rounding: a dataset rebuilt on
another kind of CPU has another checksum and the same fingerprint.
"""

from __future__ import annotations

import hashlib

import numpy as np

from ..fingerprint import Fingerprint

# The arrays whose content defines the data a model is trained on and started from.
CHECKSUM_KEYS = ("observations", "actions", "rewards", "next_observations", "terminals")


def load_transitions(dataset_id: str) -> dict[str, np.ndarray]:
    """Flattened transitions of `dataset_id` (keys as `eor_envs.data.load_transitions`)."""
    try:
        from eor_envs.data import load_transitions as data_load_transitions
    except ImportError:  # datasets part not in this checkout: read the Minari layout directly
        return _load_minari_transitions(dataset_id)
    return data_load_transitions(dataset_id)


def transitions_checksum(transitions: dict[str, np.ndarray]) -> str:
    """sha256 over the shapes, dtypes and bytes of the transition arrays in :data:`CHECKSUM_KEYS`."""
    h = hashlib.sha256()
    for key in CHECKSUM_KEYS:
        if key not in transitions:
            raise ValueError(f"transitions lack {key!r} (have {sorted(transitions)})")
        arr = np.ascontiguousarray(transitions[key])
        h.update(f"{key}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def transitions_content(transitions: dict[str, np.ndarray]) -> dict:
    """The `eor_envs.fingerprint` of the arrays in :data:`CHECKSUM_KEYS`."""
    fp = Fingerprint()
    for key in CHECKSUM_KEYS:
        if key not in transitions:
            raise ValueError(f"transitions lack {key!r} (have {sorted(transitions)})")
        fp.add_array(key, transitions[key])
    return fp.result()


def _load_minari_transitions(dataset_id: str) -> dict[str, np.ndarray]:
    import minari

    try:
        dataset = minari.load_dataset(dataset_id)
    except FileNotFoundError as err:
        raise ValueError(f"dataset {dataset_id!r} is not built (looked in the Minari root); "
                         f"build it with `eor datasets build`") from err
    parts: dict[str, list] = {}
    for ep in dataset.iterate_episodes():
        obs = np.asarray(ep.observations)
        rows = {"observations": obs[:-1], "next_observations": obs[1:], "actions": np.asarray(ep.actions),
                "rewards": np.asarray(ep.rewards), "terminals": np.asarray(ep.terminations, dtype=bool),
                "timeouts": np.asarray(ep.truncations, dtype=bool)}
        infos = ep.infos or {}
        for name in ("qpos", "qvel"):
            if name in infos:
                rows[name], rows[f"next_{name}"] = np.asarray(infos[name])[:-1], np.asarray(infos[name])[1:]
        for key, val in rows.items():
            parts.setdefault(key, []).append(val)
    if not parts:
        raise ValueError(f"dataset {dataset_id!r} has no episodes")
    return {key: np.concatenate(vals) for key, vals in parts.items()}
