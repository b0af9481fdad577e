"""Pieces shared by every agent, each defined once: ensemble layers and networks, replay buffers,
seeding, atomic checkpoints, CSV logging and progress bars."""

from .buffer import EpochReplayBuffer, ReplayBuffer, to_tensors
from .checkpoint import load_checkpoint, save_checkpoint
from .csvlog import CSVLogger, progress
from .networks import CriticEnsemble, EnsembleLinear, TanhGaussianActor, ensemble_mlp
from .seeding import derive_seed, limit_threads, seed_everything

__all__ = [
    "EpochReplayBuffer", "ReplayBuffer", "to_tensors", "load_checkpoint", "save_checkpoint", "CSVLogger",
    "progress", "CriticEnsemble", "EnsembleLinear", "TanhGaussianActor", "ensemble_mlp", "derive_seed",
    "limit_threads", "seed_everything",
]
