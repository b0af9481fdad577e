"""The saved learned model: one torch file with the weights and where they came from.

A model is only meaningful for the dataset it was trained on (its start states, its standardizer),
so the file records the dataset id and the dataset's checksum, and :func:`check_dataset` refuses
any other dataset with a clear error. Files are written to a temp path and renamed (atomic).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from ..atomic import atomic_torch_save
from .ensemble import EnsembleConfig, GaussianEnsemble

MODEL_FORMAT = 1


@dataclass(frozen=True)
class SavedModel:
    """A loaded model file: the ensemble (eval mode) and its provenance."""

    model: GaussianEnsemble
    dataset_id: str
    dataset_checksum: str
    info: dict  # training summary: holdout MSE per member, epochs, train config, ...
    path: str


def save_model(path: str | os.PathLike, model: GaussianEnsemble, dataset_id: str, dataset_checksum: str,
               info: dict | None = None, weight_dtype: torch.dtype = torch.float32) -> None:
    """Write `model` with its provenance. `weight_dtype=torch.float16` halves the file (for shipping)."""
    if not dataset_id or not dataset_checksum:
        raise ValueError("a saved model must record the dataset id and checksum it was trained on")
    state = {k: (v.to(weight_dtype) if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    atomic_torch_save({"format": MODEL_FORMAT, "config": model.config.to_dict(), "state_dict": state,
                       "dataset_id": str(dataset_id), "dataset_checksum": str(dataset_checksum),
                       "info": dict(info or {})}, path)


def load_model(path: str | os.PathLike) -> SavedModel:
    """Read a model file written by :func:`save_model` (weights always come back as float32)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no learned model at {path}; train one with `eor model train --dataset ID`")
    blob = torch.load(path, weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not an eor learned-model file (format {MODEL_FORMAT})")
    model = GaussianEnsemble(EnsembleConfig.from_dict(blob["config"]))
    model.load_state_dict({k: (v.float() if v.is_floating_point() else v) for k, v in blob["state_dict"].items()})
    model.eval()
    return SavedModel(model=model, dataset_id=blob["dataset_id"], dataset_checksum=blob["dataset_checksum"],
                      info=blob["info"], path=path)


def check_dataset(saved: SavedModel, dataset_id: str, dataset_checksum: str | None) -> None:
    """Refuse to use `saved` with any dataset but the one it was trained on (checksum None: the id only)."""
    if dataset_id != saved.dataset_id:
        raise ValueError(f"model {saved.path} was trained on dataset {saved.dataset_id!r}, not {dataset_id!r}; "
                         f"train a model for it with `eor model train --dataset {dataset_id}`")
    if dataset_checksum is not None and dataset_checksum != saved.dataset_checksum:
        raise ValueError(f"model {saved.path} was trained on a different version of {dataset_id!r} "
                         f"(checksum {saved.dataset_checksum[:12]}..., the dataset now has "
                         f"{dataset_checksum[:12]}...); retrain it with `eor model train --dataset {dataset_id}`")
