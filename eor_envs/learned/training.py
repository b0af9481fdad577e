"""Maximum-likelihood training of the dynamics ensemble, the MBPO/MOPO recipe.

* targets are (next_obs - obs, reward); inputs (obs, action) are standardized on the training split;
* a held-out split of min(20%, 1000) transitions; every member trains on its own bootstrap
  resample of the rest (the source of the members' disagreement);
* Gaussian NLL + per-layer weight decay + a 0.01 penalty on the soft log-variance bounds;
* early stopping: stop when no member improved its held-out MSE by more than 1% (relative) for 5
  epochs; each member keeps the weights of its last epoch that improved by more than 1% (MBPO's
  snapshot rule: a smaller gain is not kept); elites = the best held-out MSE;
* a resumable checkpoint written (atomically) after every epoch: the RNG state is part of it, so a
  resumed run finishes exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from ..atomic import atomic_torch_save
from .ensemble import EnsembleConfig, GaussianEnsemble

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class TrainConfig:
    """Training hyperparameters (the MOPO/MOBILE defaults) and the ensemble's shape."""

    num_members: int = 7
    num_elites: int = 5
    hidden: tuple[int, ...] = (200, 200, 200, 200)
    weight_decays: tuple[float, ...] = (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4)
    lr: float = 1e-3
    batch_size: int = 256
    holdout_fraction: float = 0.2
    max_holdout: int = 1000
    improvement_threshold: float = 0.01  # relative held-out MSE improvement that counts
    patience: int = 5  # epochs without any member improving before stopping
    max_epochs: int | None = None  # None: early stopping alone decides
    logvar_bound_coef: float = 0.01
    seed: int = 0

    def __post_init__(self):
        from ..rollout import check_count, check_number

        # Each a checked count or finite number: a threshold >= 1 would compare against NaN in the first epoch and
        # return the initial weights, one < 0 would never stop; NaN lr, 2.5 epochs ... would pass a bare comparison.
        check_number(self.lr, "TrainConfig.lr", low=0.0, open_low=True)
        check_number(self.improvement_threshold, "TrainConfig.improvement_threshold", low=0.0, high=1.0,
                     open_high=True)
        check_number(self.logvar_bound_coef, "TrainConfig.logvar_bound_coef", low=0.0)
        for name in ("batch_size", "patience", "max_holdout", "num_members", "num_elites"):
            check_count(getattr(self, name), f"TrainConfig.{name}")
        check_count(self.seed, "TrainConfig.seed", minimum=0)
        if self.max_epochs is not None:
            check_count(self.max_epochs, "TrainConfig.max_epochs")
        check_number(self.holdout_fraction, "TrainConfig.holdout_fraction", low=0.0, high=1.0, open_low=True,
                     open_high=True)
        if not 1 <= self.num_elites <= self.num_members:
            raise ValueError(f"need 1 <= num_elites <= num_members, got {self.num_elites} elites of "
                             f"{self.num_members} members")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be one or more layer widths >= 1, got {self.hidden}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "weight_decays", tuple(float(w) for w in self.weight_decays))

    def ensemble_config(self, obs_dim: int, act_dim: int) -> EnsembleConfig:
        return EnsembleConfig(obs_dim=obs_dim, act_dim=act_dim, num_members=self.num_members,
                              num_elites=self.num_elites, hidden=self.hidden, weight_decays=self.weight_decays)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"], d["weight_decays"] = list(self.hidden), list(self.weight_decays)
        return d


@dataclass(frozen=True)
class TrainResult:
    model: GaussianEnsemble
    history: list[dict] = field(repr=False)  # one record per epoch
    holdout_mse: np.ndarray  # [E] of the kept (best) weights
    holdout_nll: np.ndarray  # [E]
    initial_holdout_nll: np.ndarray  # [E] before any training
    samples_per_s: float  # training transitions per second (each through all members, fwd + bwd)
    num_holdout: int
    num_train: int


def make_training_arrays(transitions: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(inputs [n, obs+act], targets [n, obs+1]) from a transitions dict, as float32."""
    for key in ("observations", "actions", "rewards", "next_observations"):
        if key not in transitions:
            raise ValueError(f"transitions lack {key!r} (have {sorted(transitions)})")
    from ..rollout import real_array

    obs, act, nxt, rew = (real_array(transitions[k], f"transitions[{k!r}]", np.float64)
                          for k in ("observations", "actions", "next_observations", "rewards"))
    if rew.ndim == 2 and rew.shape[1] == 1:
        rew = rew[:, 0]
    if rew.ndim != 1:  # (a reshape would read [n, 2] rewards as 2n transitions' worth)
        raise ValueError(f"rewards must be [n] or [n, 1], got shape {rew.shape}")
    rew = rew[:, None]
    if not (obs.ndim == act.ndim == nxt.ndim == 2 and len(obs) == len(act) == len(nxt) == len(rew)):
        raise ValueError(f"inconsistent transition shapes: obs {obs.shape}, act {act.shape}, "
                         f"next_obs {nxt.shape}, rew {rew.shape}")
    if obs.shape != nxt.shape:
        raise ValueError(f"observations {obs.shape} and next_observations {nxt.shape} differ in shape")
    inputs = np.concatenate([obs, act], axis=1)
    targets = np.concatenate([nxt - obs, rew], axis=1)
    if not (np.isfinite(inputs).all() and np.isfinite(targets).all()):
        raise ValueError("transitions contain NaN or inf")
    return inputs.astype(np.float32), targets.astype(np.float32)


def nll_loss(model: GaussianEnsemble, x: torch.Tensor, y: torch.Tensor, bound_coef: float) -> torch.Tensor:
    """The training loss: per-member Gaussian NLL (up to constants), summed over members, + regularizers."""
    mean, logvar = model(x)
    per_member = (((mean - y) ** 2) * torch.exp(-logvar) + logvar).mean(dim=(1, 2))
    bounds = bound_coef * (model.max_logvar.sum() - model.min_logvar.sum())
    return per_member.sum() + model.decay_loss() + bounds


@torch.no_grad()
def holdout_scores(model: GaussianEnsemble, x: torch.Tensor, y: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """(MSE of the mean, Gaussian NLL per dimension) on held-out data, per member: two [E] arrays."""
    mean, logvar = model(x)
    mse = ((mean - y) ** 2).mean(dim=(1, 2))
    nll = 0.5 * (((mean - y) ** 2) * torch.exp(-logvar) + logvar + np.log(2 * np.pi)).mean(dim=(1, 2))
    return mse.numpy().astype(np.float64), nll.numpy().astype(np.float64)


def train_ensemble(transitions: dict[str, np.ndarray], config: TrainConfig = TrainConfig(), *,
                   checkpoint_path: str | os.PathLike | None = None, identity: dict | None = None,
                   progress: bool = False, callback: Callable[[dict], None] | None = None,
                   keep_checkpoint: bool = False) -> TrainResult:
    """Train an ensemble on `transitions` (keys observations, actions, rewards, next_observations).

    With `checkpoint_path`, the full training state is saved there after every epoch and a run
    finding a checkpoint resumes from it; `identity` (e.g. dataset id and checksum) is stored in the
    checkpoint and a checkpoint with another identity or config is refused. The checkpoint is removed
    once training finishes, unless `keep_checkpoint` (a caller that saves the model removes it after
    the save, so a failed save loses no training). `callback(record)` is called after each epoch (and its checkpoint).
    """
    inputs, targets = make_training_arrays(transitions)
    n = len(inputs)
    n_hold = min(int(config.holdout_fraction * n), config.max_holdout)
    if n_hold < 1 or n - n_hold < 1:
        raise ValueError(f"need enough transitions for a held-out split and a training set, got {n}")
    obs_dim = targets.shape[1] - 1
    act_dim = inputs.shape[1] - obs_dim
    ens_cfg = config.ensemble_config(obs_dim, act_dim)
    identity = {"config": config.to_dict(), "num_transitions": n, **(identity or {})}

    rng = np.random.default_rng(config.seed)
    perm = rng.permutation(n)
    hold_x, hold_y = torch.from_numpy(inputs[perm[:n_hold]]), torch.from_numpy(targets[perm[:n_hold]])
    train_x, train_y = torch.from_numpy(inputs[perm[n_hold:]]), torch.from_numpy(targets[perm[n_hold:]])
    n_train = len(train_x)
    model = GaussianEnsemble(ens_cfg, seed=config.seed)
    model.set_standardizer(train_x)
    # fused: one kernel per parameter update (measured ~15% faster training steps on CPU)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    # Bootstrap: each member trains on its own resample (with replacement) of the training split.
    boot = torch.from_numpy(rng.integers(0, n_train, size=(config.num_members, n_train)))
    init_mse, init_nll = holdout_scores(model, hold_x, hold_y)
    best_mse = np.full(config.num_members, np.inf)
    best_params = [p.detach().clone() for p in model.member_parameters()]
    epoch, since_update, history, train_time = 0, 0, [], 0.0

    ckpt = None if checkpoint_path is None else os.fspath(checkpoint_path)
    if ckpt is not None and os.path.exists(ckpt):
        state = torch.load(ckpt, weights_only=True)
        if state.get("format") != CHECKPOINT_FORMAT or json.loads(state["identity"]) != _jsonable(identity):
            raise ValueError(f"checkpoint {ckpt} belongs to another training run (dataset or config differ); "
                             f"delete it or choose another output path")
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = json.loads(state["rng"])
        best_mse = state["best_mse"].numpy().copy()
        best_params = list(state["best_params"])
        epoch, since_update = int(state["epoch"]), int(state["since_update"])
        history, train_time = json.loads(state["history"]), float(state["train_time"])

    bar = _progress_bar(progress, config.max_epochs, epoch)
    try:
        while not _finished(history, since_update, epoch, config):
            epoch += 1
            t0 = time.perf_counter()
            order = torch.from_numpy(rng.permuted(np.broadcast_to(np.arange(n_train), boot.shape), axis=1))
            idx = torch.gather(boot, 1, order)  # each member visits its bootstrap sample in a fresh order
            model.train()
            for start in range(0, n_train, config.batch_size):
                b = idx[:, start:start + config.batch_size]
                loss = nll_loss(model, train_x[b], train_y[b], config.logvar_bound_coef)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
            train_time += time.perf_counter() - t0
            mse, nll = holdout_scores(model, hold_x, hold_y)
            # A member that diverges (at any epoch) is an error: before its first finite epoch nothing would
            # "improve" and its initial weights would be returned; after it, its NaN has spread through the
            # log-variance bounds all members share, which no member's snapshot restores.
            bad = ~(np.isfinite(mse) & np.isfinite(nll))
            if bad.any():
                raise ValueError(f"held-out MSE is not finite at epoch {epoch} (members {np.flatnonzero(bad).tolist()}"
                                 "): training diverged; try a lower lr")
            improved = mse < best_mse * (1.0 - config.improvement_threshold)
            mask = torch.from_numpy(improved)
            for p, best in zip(model.member_parameters(), best_params, strict=True):
                best[mask] = p.detach()[mask]
            best_mse = np.where(improved, mse, best_mse)
            since_update = 0 if improved.any() else since_update + 1
            record = {"epoch": epoch, "train_loss": float(loss.detach()), "holdout_mse": mse.tolist(),
                      "holdout_nll": nll.tolist(), "improved": improved.tolist(), "since_update": since_update}
            history.append(record)
            if ckpt is not None:
                atomic_torch_save({
                    "format": CHECKPOINT_FORMAT, "identity": json.dumps(_jsonable(identity)),
                    "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "rng": json.dumps(rng.bit_generator.state), "best_mse": torch.from_numpy(best_mse),
                    "best_params": best_params, "epoch": epoch, "since_update": since_update,
                    "history": json.dumps(history), "train_time": train_time}, ckpt)
            bar.update(1)
            bar.set_postfix(mse=f"{np.min(mse):.4g}", since_update=since_update)
            if callback is not None:
                callback(record)
    finally:
        bar.close()

    with torch.no_grad():  # every member keeps its snapshot (its last > 1 % improvement)
        for p, best in zip(model.member_parameters(), best_params, strict=True):
            p.copy_(best)
    mse, nll = holdout_scores(model, hold_x, hold_y)
    model.set_elites(np.argsort(mse, kind="stable")[:config.num_elites])
    model.eval()
    if ckpt is not None and os.path.exists(ckpt) and not keep_checkpoint:
        os.remove(ckpt)
    return TrainResult(model=model, history=history, holdout_mse=mse, holdout_nll=nll,
                       initial_holdout_nll=init_nll,
                       samples_per_s=n_train * epoch / train_time if train_time > 0 else float("nan"),
                       num_holdout=n_hold, num_train=n_train)


def _finished(history: list, since_update: int, epoch: int, config: TrainConfig) -> bool:
    if not history:
        return False
    return since_update >= config.patience or (config.max_epochs is not None and epoch >= config.max_epochs)


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, sort_keys=True))


def _progress_bar(enabled: bool, total: int | None, initial: int):
    from tqdm.auto import tqdm
    return tqdm(total=total, initial=initial, desc="model epochs", unit="epoch", disable=not enabled)
