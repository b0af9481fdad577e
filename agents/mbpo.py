"""The model-based loop of the paper's Algorithms 1 and 2 (MBPO-style, as used by MOPO and RAVL).

Each epoch:
  1. (collect) reset the rollout vector env (starts from mu0 or a dataset, seeded per epoch) and run
     the current stochastic policy until every rollout is done (k steps for a truncated-rollout env);
     the transitions go into a buffer that retains the last `buffer_retain_epochs` epochs;
  2. (patch) an optional value-patch hook rewrites per-transition target values (SAC-OraclePatch);
  3. (train) `updates_per_epoch` agent updates on batches that mix offline data at ratio r: round(r B) rows of
     each batch of B from the dataset, the rest from the rollout buffer (13 of 256 at r = 0.05, where OfflineRL-Kit's
     MOPO/MOBILE trainers take int(r B) = 12: a departure kept because the archived runs used it).

The loop talks to the dynamics only through the Gymnasium vector API (`reset(seed=)`, `step`,
`info`), so the true grid world, the true MuJoCo simulator and a learned ensemble are
interchangeable. Transition flags the env reports per step (e.g. the grid world's exact
`info["edge_of_reach"]`) are stored as the buffer field `edge` when present.
A run checkpoints atomically every `checkpoint_every` epochs and resumes from the last checkpoint
with identical results (all random streams are derived from the seed and saved).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode

from eor_envs.rollout import check_count, check_number

from .common.buffer import EpochReplayBuffer, ReplayBuffer
from .common.checkpoint import load_checkpoint, refuse_config_changes, remove_outputs, save_checkpoint
from .common.csvlog import CSVLogger, progress
from .common.seeding import derive_seed


@dataclass(frozen=True)
class MBPOConfig:
    epochs: int = 3000
    num_rollouts: int = 50_000  # rollouts per epoch (the env's num_envs); table 6
    updates_per_epoch: int = 1000
    buffer_retain_epochs: int = 5
    real_ratio: float = 0.0  # share of each batch drawn from the offline data (grid world: 0)
    patch_every: int = 0  # also refresh the value patch every this many updates (0: once per epoch)
    checkpoint_every: int = 10
    trajectories_kept: int = 32  # rollouts of the last epoch kept whole for plots (figure 4)

    def __post_init__(self):
        for name, minimum in (("epochs", 0), ("num_rollouts", 1), ("updates_per_epoch", 0),
                              ("buffer_retain_epochs", 1), ("patch_every", 0), ("checkpoint_every", 1),
                              ("trajectories_kept", 0)):
            check_count(getattr(self, name), name, minimum)
        check_number(self.real_ratio, "real_ratio", low=0, high=1)


class ValuePatchHook(Protocol):
    """Rewrites target values in the buffer: declares its buffer `fields` and refreshes them in place."""

    fields: dict

    def refresh(self, arrays: dict[str, np.ndarray], agent) -> dict[str, float]: ...


class Agent(Protocol):
    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]: ...
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray: ...
    def state_dict(self) -> dict: ...
    def load_state_dict(self, state: dict) -> None: ...


MAX_ROLLOUT_STEPS = 10_000  # a rollout env truncates at its k; an env that never does would fill memory forever


def _check_env(env, agent_config, patch_hook) -> tuple[int, int]:
    """(obs_dim, act_dim) of a vector env fit for the loop: continuous (Box) actions in the agent's bounds and its
    observation size, autoreset off (an autoresetting env would put the next rollout's first observation where
    the last one's final next state belongs), and the rollout length a value-patch hook was made for."""
    env_k, hook_k = getattr(getattr(env, "unwrapped", env), "rollout_length", None), getattr(patch_hook, "k", None)
    if env_k is not None and hook_k is not None and env_k != hook_k:  # it would patch other states, or none
        raise ValueError(f"the value-patch hook is for rollouts of k = {hook_k}, the env's are of k = {env_k}")
    space = env.single_action_space
    if not isinstance(space, Box):
        raise ValueError(f"the env's action space is {space}; the agents need continuous (Box) actions")
    obs_dim, act_dim = int(np.prod(env.single_observation_space.shape)), int(np.prod(space.shape))
    mode = getattr(env, "metadata", {}).get("autoreset_mode")
    if mode is not None and mode != AutoresetMode.DISABLED:
        raise ValueError(f"the env autoresets ({mode}); the loop needs a truncated-rollout env with autoreset "
                         "disabled (gym.make_vec of an eor rollout env, or autoreset_mode=AutoresetMode.DISABLED)")
    for name, have in (("obs_dim", obs_dim), ("act_dim", act_dim)):
        want = getattr(agent_config, name, None)
        if want is not None and want != have:
            raise ValueError(f"the agent's {name} is {want}, the env's {have}")
    bound = getattr(agent_config, "max_action", None)
    finite = np.isfinite(space.low).all() and np.isfinite(space.high).all()  # ClipAction widens to +-inf: fine
    if bound is not None and finite and not (np.allclose(space.low, -bound) and np.allclose(space.high, bound)):
        raise ValueError(f"the env's actions lie in [{np.min(space.low)}, {np.max(space.high)}], the agent's in "
                         f"[-{bound}, {bound}] (set its max_action, or rescale the env's actions)")
    return obs_dim, act_dim


class MBPO:
    """Trains `agent` on rollouts of its own policy in the vector env `env` (autoreset disabled).

    `env=None` with `real_ratio = 1` is the model-free offline case (SAC-N, EDAC, BC): no rollouts,
    every batch from `offline`, the same logging, checkpoints and resume."""

    def __init__(self, agent: Agent, env, config: MBPOConfig, seed: int = 0, offline: dict | None = None,
                 patch_hook: ValuePatchHook | None = None, batch_size: int | None = None, device: str = "cpu"):
        if env is None:
            if offline is None or config.real_ratio != 1.0:
                raise ValueError("without a rollout env (env=None) training needs offline data and real_ratio=1")
            obs_dim, act_dim = int(np.shape(offline["obs"])[1]), int(np.shape(offline["act"])[1])
        else:
            if env.num_envs != config.num_rollouts:
                raise ValueError(f"env has num_envs={env.num_envs}, config.num_rollouts={config.num_rollouts}")
            obs_dim, act_dim = _check_env(env, getattr(agent, "config", None), patch_hook)
        if config.real_ratio > 0 and offline is None:
            raise ValueError("real_ratio > 0 needs offline data")
        # The batch size is the agent's (SACConfig/BCConfig.batch_size) unless given; the two may not disagree.
        own = getattr(getattr(agent, "config", None), "batch_size", None)
        if batch_size is not None and own is not None and batch_size != own:
            raise ValueError(f"batch_size={batch_size} but the agent's config has batch_size={own}")
        batch_size = batch_size if batch_size is not None else own if own is not None else 256
        self.agent, self.env, self.config, self.seed = agent, env, config, seed
        self.patch_hook, self.batch_size, self.device = patch_hook, batch_size, device
        fields = {"edge": ((), bool), **(patch_hook.fields if patch_hook is not None else {})}
        self.buffer = EpochReplayBuffer(obs_dim, act_dim, config.buffer_retain_epochs, extra_fields=fields)
        self.offline = None
        if offline is not None:
            self.offline = ReplayBuffer(obs_dim, act_dim, len(offline["obs"]))
            self.offline.add(offline["obs"], offline["act"], offline["rew"], offline["next_obs"], offline["done"])
        self.batch_rng = np.random.default_rng(derive_seed(seed, "batches"))
        self.epoch = 0  # epochs completed
        self.last_collect_s = 0.0  # wall seconds of the last epoch's rollouts
        self.last_trajectories: np.ndarray | None = None  # [m, k+1, obs_dim] of the last collection

    # ------------------------------------------------------------------------------------ collect
    def collect(self) -> dict[str, float]:
        """Run one batch of rollouts of the current (stochastic) policy into the buffer."""
        if self.env is None:  # model-free offline: nothing to collect
            return {}
        self.buffer.new_epoch()
        obs, _ = self.env.reset(seed=derive_seed(self.seed, "rollouts", self.epoch))
        running = np.ones(self.env.num_envs, dtype=bool)
        m = min(self.config.trajectories_kept, self.env.num_envs)
        traj = [np.asarray(obs[:m], dtype=np.float32)]
        n_trans, n_edge, rew_sum = 0, 0, 0.0
        steps = 0
        while running.any():
            if steps == MAX_ROLLOUT_STEPS:
                raise ValueError(f"{int(running.sum())} rollouts still running after {steps:,} steps: the loop needs "
                                 "an env that truncates every rollout (k steps)")
            steps += 1
            act = self.agent.act(obs, deterministic=False)
            nxt, rew, term, trunc, info = self.env.step(act)
            edge = np.asarray(info.get("edge_of_reach", np.zeros(len(obs), dtype=bool)), dtype=bool)
            r = running
            self.buffer.add(obs[r], act[r], rew[r], nxt[r], term[r], edge=edge[r])
            n_trans += int(r.sum())
            n_edge += int(edge[r].sum())
            rew_sum += float(np.asarray(rew)[r].sum())
            traj.append(np.asarray(nxt[:m], dtype=np.float32))
            running = running & ~(term | trunc)
            obs = nxt
        self.last_trajectories = np.stack(traj, axis=1)
        return {"rollout_transitions": n_trans, "rollout_edge_share": n_edge / max(n_trans, 1),
                "rollout_reward_mean": rew_sum / max(n_trans, 1)}

    # ------------------------------------------------------------------------------------ train
    def sample_batch(self) -> dict[str, torch.Tensor]:
        n_real = int(round(self.config.real_ratio * self.batch_size)) if self.offline is not None else 0
        if n_real == self.batch_size:  # r = 1: the rollout buffer is not used (and may be empty)
            return self.offline.sample(n_real, self.batch_rng, self.device)
        batch = self.buffer.sample(self.batch_size - n_real, self.batch_rng, self.device)
        if n_real:
            real = self.offline.sample(n_real, self.batch_rng, self.device)
            for k, v in batch.items():  # offline transitions carry no patch and are not edge-of-reach
                extra = real[k] if k in real else torch.zeros((n_real, *v.shape[1:]), dtype=v.dtype,
                                                              device=v.device)
                batch[k] = torch.cat([v, extra])
        return batch

    def refresh_patch(self) -> dict[str, float]:
        if self.patch_hook is None:
            return {}
        return self.patch_hook.refresh(self.buffer.arrays(), self.agent)

    def train_epoch(self, show_progress: bool = False) -> dict[str, float]:
        """collect, patch, then `updates_per_epoch` updates; returns the epoch's mean metrics."""
        c = self.config
        t0 = time.perf_counter()
        stats = self.collect()
        self.last_collect_s = time.perf_counter() - t0  # not a metrics column: the grid world's CSVs stay as they are
        stats.update(self.refresh_patch())
        sums: dict[str, float] = {}
        for i in progress(range(c.updates_per_epoch), desc=f"epoch {self.epoch + 1}", enabled=show_progress):
            if c.patch_every and i and i % c.patch_every == 0:
                self.refresh_patch()
            m = self.agent.update(self.sample_batch())
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + v
        self.epoch += 1
        stats.update({k: v / max(c.updates_per_epoch, 1) for k, v in sums.items()})
        stats["buffer_size"] = len(self.buffer)
        return stats

    # ------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {"epoch": self.epoch, "config": asdict(self.config), "seed": self.seed,
                "agent": self.agent.state_dict(), "buffer": self.buffer.state_dict(),
                "batch_rng": self.batch_rng.bit_generator.state, "last_trajectories": self.last_trajectories}

    def load_state_dict(self, state: dict) -> None:
        if state["seed"] != self.seed:
            raise ValueError(f"checkpoint is for seed {state['seed']}, this run has seed {self.seed}")
        # a run may be continued to more epochs; its other settings are the run's
        refuse_config_changes("MBPO config", state["config"], self.config,
                              ignore=("epochs", "checkpoint_every", "trajectories_kept"))
        if int(state["epoch"]) > self.config.epochs:  # else the run would "finish" untouched, its spec saying fewer
            raise ValueError(f"the checkpoint has trained {int(state['epoch'])} epochs, more than the "
                             f"{self.config.epochs} asked for: ask for at least {int(state['epoch'])} (a run is "
                             "extended, never cut back; a shorter run needs a run directory of its own)")
        self.buffer.check_state_dict(state["buffer"])  # every check before anything is loaded: a refusal leaves
        self.agent.load_state_dict(state["agent"])  # this object as it was (the agent checks its config first)
        self.buffer.load_state_dict(state["buffer"])
        self.epoch = int(state["epoch"])
        self.batch_rng.bit_generator.state = state["batch_rng"]
        self.last_trajectories = state["last_trajectories"]

    # ------------------------------------------------------------------------------------ run
    def run(self, run_dir: str | Path | None = None, on_epoch: Callable[[MBPO, dict], dict] | None = None,
            resume: bool = True, show_progress: bool = False, extra_state: dict | None = None,
            on_start: Callable[[MBPO], None] | None = None) -> list[dict]:
        """Train to `config.epochs`, logging one CSV row per epoch to `run_dir/metrics.csv` and
        checkpointing to `run_dir/checkpoint.pt`; `on_epoch(self, row)` may add diagnostic columns.
        `extra_state` (a dict the caller mutates, e.g. diagnostic histories) is checkpointed too.
        `on_start(self)` runs once the checkpoint is loaded (or the run starts over), before the first epoch:
        the place for a caller's writes to the run directory, which a damaged or mismatched checkpoint must
        not reach. Returns the rows of this call."""
        c = self.config
        logger = ckpt = None
        if run_dir is not None:
            run_dir = Path(run_dir)
            logger, ckpt = CSVLogger(run_dir / "metrics.csv"), run_dir / "checkpoint.pt"
            if resume and ckpt.is_file():
                state = load_checkpoint(ckpt, expect="mbpo")
                try:
                    self.load_state_dict(state["mbpo"])
                except (KeyError, TypeError, AttributeError, IndexError) as err:  # (its refusals are ValueErrors)
                    raise ValueError(f"{ckpt} is damaged: it holds no MBPO state ({type(err).__name__}: {err}); "
                                     "rerun with --no-resume (resume=False) to start the run over") from err
                if extra_state is not None:
                    extra_state.clear()
                    extra_state.update(state.get("extra", {}))
                logged = [int(float(r["epoch"])) for r in logger.rows()]
                if [e for e in logged if e <= self.epoch] != list(range(1, self.epoch + 1)):
                    raise ValueError(f"{logger.path} does not log the checkpoint's {self.epoch} epochs (it has "
                                     f"{len(logged)} rows): restore it, or rerun with --no-resume to start over")
                logger.resume_from(self.epoch)
            else:  # starting over: the old checkpoint goes too, or a later resume would continue the old run
                remove_outputs(run_dir, ckpt.name)
                logger.start_fresh()
        if on_start is not None:
            on_start(self)
        rows = []
        while self.epoch < c.epochs:
            row = {"epoch": self.epoch + 1, **self.train_epoch(show_progress)}
            if on_epoch is not None:
                row.update(on_epoch(self, row))
            rows.append(row)
            if logger is not None:
                logger.log(row)
                if self.epoch % c.checkpoint_every == 0 or self.epoch == c.epochs:
                    save_checkpoint(ckpt, {"mbpo": self.state_dict(), "extra": extra_state or {}})
        return rows
