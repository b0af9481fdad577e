"""Seeding: every random stream of a run derives from one integer seed, so that the same seed
gives identical metrics and a resumed run continues the same streams."""

from __future__ import annotations

import os
import random

import numpy as np
import torch


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's legacy and torch's global generators (agents also own private ones)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def derive_seed(seed: int, *keys: int | str) -> int:
    """A well-mixed 63-bit seed for a sub-stream (e.g. `derive_seed(seed, "rollouts", epoch)`).

    A string key counts by its first 8 bytes only, and NumPy's SeedSequence drops trailing zero words (so
    `(seed, "x", 0)` is `(seed, "x")`): kept as they are, since every archived run's streams come from them. So
    give string keys distinct first 8 bytes, pass numbers as keys of their own (not inside a string), and do not
    use one key list as another's prefix-with-zeros.
    """
    words = [seed] + [k if isinstance(k, int) else int.from_bytes(k.encode(), "little") % 2**63 for k in keys]
    return int(np.random.SeedSequence(words).generate_state(2, np.uint32).view(np.uint64)[0] >> np.uint64(1))


def limit_threads(num_threads: int = 1) -> None:
    """Keep a run on `num_threads` CPU cores (the project's machines are shared)."""
    os.environ.setdefault("OMP_NUM_THREADS", str(num_threads))
    torch.set_num_threads(num_threads)
