"""Replay buffers: a fixed-capacity ring (`ReplayBuffer`) and the model-based rollout buffer that
keeps the transitions of the last `retain_epochs` epochs (`EpochReplayBuffer`, MBPO's
"buffer retain epochs" of the paper's table 6).

Both store numpy arrays; `sample(n, generator)` draws uniformly with replacement using the given
`np.random.Generator` (so sampling is reproducible and resumable) and returns float32 tensors.
Extra per-transition fields (e.g. the grid world's exact `edge_of_reach` flags, or a value patch)
are declared with `extra_fields={"name": (shape, dtype)}` and are returned by `sample` too.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

CORE_FIELDS = ("obs", "act", "rew", "next_obs", "done")


def _full_batch(obs_dim, act_dim, extra_fields, obs, act, rew, next_obs, done, extra) -> dict[str, np.ndarray]:
    """The checked core fields plus every declared extra field (zeros where not given)."""
    batch = _check_batch(obs_dim, act_dim, obs, act, rew, next_obs, done)
    n = len(batch["obs"])
    unknown = set(extra) - set(extra_fields)
    if unknown:
        raise ValueError(f"unknown buffer fields {sorted(unknown)}; declared: {sorted(extra_fields)}")
    for k, (shape, dt) in extra_fields.items():
        batch[k] = np.asarray(extra[k], dtype=dt) if k in extra else np.zeros((n, *shape), dtype=dt)
    return batch


def _check_batch(obs_dim: int, act_dim: int, obs, act, rew, next_obs, done) -> dict[str, np.ndarray]:
    obs, act, next_obs = (np.asarray(x, dtype=np.float32) for x in (obs, act, next_obs))
    rew, done = np.asarray(rew, dtype=np.float32), np.asarray(done, dtype=np.float32)
    n = len(obs)
    for name, arr, shape in (("obs", obs, (n, obs_dim)), ("act", act, (n, act_dim)), ("rew", rew, (n,)),
                             ("next_obs", next_obs, (n, obs_dim)), ("done", done, (n,))):
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {list(shape)}, got {list(arr.shape)}")
    return {"obs": obs, "act": act, "rew": rew, "next_obs": next_obs, "done": done}


def to_tensors(arrays: dict[str, np.ndarray], device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """numpy batch -> tensors (float32 except bool fields)."""
    out = {}
    for k, v in arrays.items():
        t = torch.from_numpy(np.ascontiguousarray(v))
        out[k] = (t if t.dtype == torch.bool else t.float()).to(device)
    return out


class ReplayBuffer:
    """Ring buffer of `capacity` transitions; the oldest are overwritten first."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, extra_fields: dict | None = None):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, int(capacity)
        self.extra_fields = dict(extra_fields or {})
        shapes = {"obs": ((obs_dim,), np.float32), "act": ((act_dim,), np.float32), "rew": ((), np.float32),
                  "next_obs": ((obs_dim,), np.float32), "done": ((), np.float32), **self.extra_fields}
        self.data = {k: np.zeros((self.capacity, *shape), dtype=dt) for k, (shape, dt) in shapes.items()}
        self.size = 0
        self._ptr = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, done, **extra) -> None:
        batch = _full_batch(self.obs_dim, self.act_dim, self.extra_fields, obs, act, rew, next_obs, done, extra)
        n = len(batch["obs"])
        if n >= self.capacity:  # keep only the newest `capacity`
            for k, v in batch.items():
                self.data[k][:] = v[n - self.capacity:]
            self._ptr, self.size = 0, self.capacity
            return
        idx = (self._ptr + np.arange(n)) % self.capacity
        for k, v in batch.items():
            self.data[k][idx] = v
        self._ptr = int((self._ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def arrays(self) -> dict[str, np.ndarray]:
        """Views of the stored transitions (not in insertion order once the ring wrapped)."""
        return {k: v[: self.size] for k, v in self.data.items()}

    def sample(self, n: int, generator: np.random.Generator, device: str | torch.device = "cpu"
               ) -> dict[str, torch.Tensor]:
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        idx = generator.integers(0, self.size, size=n)
        return to_tensors({k: v[idx] for k, v in self.data.items()}, device)

    def state_dict(self) -> dict:
        data = {k: v[: self.size].copy() for k, v in self.data.items()}
        return {"size": self.size, "ptr": self._ptr, "data": data}

    def load_state_dict(self, state: dict) -> None:
        self.size, self._ptr = int(state["size"]), int(state["ptr"])
        for k, v in state["data"].items():
            self.data[k][: self.size] = v


class EpochReplayBuffer:
    """Keeps the transitions added in the last `retain_epochs` epochs (call `new_epoch()` first).

    Storage is one concatenated array per field, rebuilt once per epoch, so sampling is a single
    fancy-index. `arrays()` gives the fields in insertion order; a value-patch hook may write into
    its fields in place (see `agents.mbpo`).
    """

    def __init__(self, obs_dim: int, act_dim: int, retain_epochs: int, extra_fields: dict | None = None):
        if retain_epochs < 1:
            raise ValueError(f"retain_epochs must be >= 1, got {retain_epochs}")
        self.obs_dim, self.act_dim, self.retain_epochs = obs_dim, act_dim, int(retain_epochs)
        self.extra_fields = dict(extra_fields or {})
        self._epochs: deque[dict[str, np.ndarray]] = deque(maxlen=self.retain_epochs)
        self._flat: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return sum(len(e["obs"]) for e in self._epochs)

    def new_epoch(self) -> None:
        self._epochs.append({})
        self._flat = None

    def add(self, obs, act, rew, next_obs, done, **extra) -> None:
        if not self._epochs:
            raise ValueError("call new_epoch() before add()")
        batch = _full_batch(self.obs_dim, self.act_dim, self.extra_fields, obs, act, rew, next_obs, done, extra)
        cur = self._epochs[-1]
        for k, v in batch.items():
            cur[k] = np.concatenate([cur[k], v]) if k in cur else v
        self._flat = None

    def arrays(self) -> dict[str, np.ndarray]:
        """All retained transitions, oldest epoch first (writable: hooks patch fields in place)."""
        if self._flat is None:
            epochs = [e for e in self._epochs if e]
            if not epochs:
                raise ValueError("the buffer is empty")
            self._flat = {k: np.concatenate([e[k] for e in epochs]) for k in epochs[0]}
            # Keep per-epoch views into the flat arrays so in-place patches persist across epochs.
            start = 0
            for e in epochs:
                n = len(e["obs"])
                for k in e:
                    e[k] = self._flat[k][start:start + n]
                start += n
        return self._flat

    def sample(self, n: int, generator: np.random.Generator, device: str | torch.device = "cpu"
               ) -> dict[str, torch.Tensor]:
        flat = self.arrays()
        idx = generator.integers(0, len(flat["obs"]), size=n)
        return to_tensors({k: v[idx] for k, v in flat.items()}, device)

    def state_dict(self) -> dict:
        epochs = [{k: v.copy() for k, v in e.items()} for e in self._epochs]
        return {"retain_epochs": self.retain_epochs, "epochs": epochs}

    @classmethod
    def from_state_dict(cls, state: dict) -> EpochReplayBuffer:
        """The buffer that saved `state`, with its fields (a probe reads a run's buffer without the run's loop)."""
        first = next((e for e in state["epochs"] if e), None)
        if first is None:
            raise ValueError("the checkpoint's buffer holds no transitions")
        core = ("obs", "act", "rew", "next_obs", "done")
        extra = {k: (v.shape[1:], v.dtype) for k, v in first.items() if k not in core}
        buffer = cls(first["obs"].shape[1], first["act"].shape[1], int(state["retain_epochs"]), extra_fields=extra)
        buffer.load_state_dict(state)
        return buffer

    def check_state_dict(self, state: dict) -> None:
        """ValueError if `state` is of a buffer with other settings or fields (nothing is loaded)."""
        if int(state["retain_epochs"]) != self.retain_epochs:
            raise ValueError(f"checkpoint retains {state['retain_epochs']} epochs, "
                             f"this buffer {self.retain_epochs}")
        fields = {"obs", "act", "rew", "next_obs", "done", *self.extra_fields}
        for e in state["epochs"]:
            if e and set(e) != fields:  # e.g. a value-patch hook added or dropped since the checkpoint
                raise ValueError(f"the checkpoint's buffer holds the fields {sorted(e)}, this run's "
                                 f"{sorted(fields)} (a value-patch hook or its fields changed?)")

    def load_state_dict(self, state: dict) -> None:
        self.check_state_dict(state)
        self._epochs = deque((dict(e) for e in state["epochs"]), maxlen=self.retain_epochs)
        self._flat = None
