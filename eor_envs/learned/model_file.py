"""The saved learned model: one torch file with the weights and where they came from.

A model is only meaningful for the dataset it was trained on (its start states, its standardizer),
so the file records the dataset id and the dataset's checksum, and :func:`check_dataset` refuses
any other dataset with a clear error. Files are written to a temp path and renamed (atomic).
The file also records the data's content fingerprint (`eor_envs.fingerprint`), so the same dataset rebuilt
on another kind of CPU, whose floats differ in the last bits, is accepted; for the shipped models, trained
before files recorded it, `models/dataset_content.json` holds it, keyed by their dataset checksum.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..atomic import atomic_torch_save
from ..fingerprint import compare_fingerprints
from .ensemble import EnsembleConfig, GaussianEnsemble

# {dataset checksum a shipped model records: content fingerprint of that dataset rebuilt on an AVX2 host}, for the
# rebuilds that differ from the training data only by rounding (docs/models.md).
SHIPPED_CONTENT = Path(__file__).parent / "models" / "dataset_content.json"

MODEL_FORMAT = 1


@dataclass(frozen=True)
class SavedModel:
    """A loaded model file: the ensemble (eval mode) and its provenance."""

    model: GaussianEnsemble
    dataset_id: str
    dataset_checksum: str
    info: dict  # training summary: holdout MSE per member, epochs, train config, ...
    path: str
    dataset_content: dict | None = None  # eor_envs.fingerprint of the training data (None: not recorded)


def save_model(path: str | os.PathLike, model: GaussianEnsemble, dataset_id: str, dataset_checksum: str,
               info: dict | None = None, weight_dtype: torch.dtype = torch.float32,
               dataset_content: dict | None = None) -> None:
    """Write `model` with its provenance. `weight_dtype=torch.float16` halves the file (for shipping)."""
    if not dataset_id or not dataset_checksum:
        raise ValueError("a saved model must record the dataset id and checksum it was trained on")
    # Only the layers in `weight_dtype`: the standardizer and the log-variance bounds stay float32 (an input std
    # below ~3e-8 is 0 in float16, which would make every prediction NaN), and they are a few numbers.
    state = {k: (v.to(weight_dtype) if v.is_floating_point() and k.startswith("layers.") else v)
             for k, v in model.state_dict().items()}
    atomic_torch_save({"format": MODEL_FORMAT, "config": model.config.to_dict(), "state_dict": state,
                       "dataset_id": str(dataset_id), "dataset_checksum": str(dataset_checksum),
                       "dataset_content": _plain(dataset_content, "dataset_content"),
                       "info": _plain(dict(info or {}), "info")}, path)


def _plain(value, name: str):
    """`value` in JSON's types (NumPy scalars and arrays as Python numbers and lists): load_model reads with
    weights_only=True, which refuses NumPy objects, so a file holding one could be written but not read."""
    def default(obj):
        if isinstance(obj, np.ndarray | np.generic):
            return obj.tolist()
        raise TypeError(f"{name} holds a {type(obj).__name__} ({obj!r}): give numbers, strings, lists or dicts")

    try:
        return json.loads(json.dumps(value, default=default))
    except (TypeError, ValueError) as err:
        raise ValueError(f"cannot save the model: {err}") from None


def load_model(path: str | os.PathLike) -> SavedModel:
    """Read a model file written by :func:`save_model` (weights always come back as float32)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path} is a directory, not a learned model file (give the .pt file)")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no learned model at {path}; train one with `eor model train --dataset ID`")
    try:
        blob = torch.load(path, weights_only=True)
    except Exception as err:  # random bytes, a truncated file, a pickle of other objects: all say the same
        # (torch's own text suggests weights_only=False, which a file of unknown origin must not get)
        raise ValueError(f"{path} is not an eor learned-model file (format {MODEL_FORMAT}): torch.load "
                         f"could not read it ({type(err).__name__})") from err
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not an eor learned-model file (format {MODEL_FORMAT})")
    try:  # a file of the right format whose fields are not what save_model writes: damaged, or not ours
        model = GaussianEnsemble(EnsembleConfig.from_dict(blob["config"]))
        model.load_state_dict({k: (v.float() if v.is_floating_point() else v) for k, v in blob["state_dict"].items()})
        model.set_elites(model.elites.clone())  # checked: distinct indices of members
        content = blob.get("dataset_content") or _shipped_content().get(blob["dataset_checksum"])
        saved = SavedModel(model=model.eval(), dataset_id=blob["dataset_id"], dataset_checksum=blob["dataset_checksum"],
                           info=blob["info"], path=path, dataset_content=content)
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as err:
        raise ValueError(f"{path} is not an eor learned-model file (format {MODEL_FORMAT}): a damaged field "
                         f"({type(err).__name__}: {err})") from err
    if not (isinstance(saved.dataset_id, str) and isinstance(saved.dataset_checksum, str)
            and isinstance(saved.info, dict)):
        raise ValueError(f"{path} is not an eor learned-model file (format {MODEL_FORMAT}): its dataset_id, "
                         "dataset_checksum or info has the wrong type")
    return saved


def _shipped_content() -> dict:
    return json.loads(SHIPPED_CONTENT.read_text()) if SHIPPED_CONTENT.is_file() else {}


def check_dataset(saved: SavedModel, dataset_id: str, dataset_checksum: str | None,
                  dataset_content: dict | None = None) -> None:
    """Refuse to use `saved` with any dataset but the one it was trained on (checksum None: the id only); a
    different checksum passes when both content fingerprints are known and match (another CPU's rounding)."""
    if dataset_id != saved.dataset_id:
        from ..data.ids import MUJOCO_IDS

        fix = (f"train a model for it with `eor model train --dataset {dataset_id}`" if dataset_id in MUJOCO_IDS
               else "models are of MuJoCo datasets' dynamics")
        raise ValueError(f"model {saved.path} was trained on dataset {saved.dataset_id!r}, not {dataset_id!r}; {fix}")
    same_content = (dataset_content is not None and saved.dataset_content is not None
                    and not compare_fingerprints(saved.dataset_content, dataset_content, "dataset"))
    if dataset_checksum is not None and dataset_checksum != saved.dataset_checksum and not same_content:
        raise ValueError(f"model {saved.path} was trained on a different version of {dataset_id!r} "
                         f"(checksum {saved.dataset_checksum[:12]}..., the dataset now has "
                         f"{dataset_checksum[:12]}...; policy datasets built on another kind of CPU can differ, "
                         f"docs/datasets.md); retrain it with `eor model train --dataset {dataset_id}`")
