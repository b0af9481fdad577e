"""Online SAC on the Gymnasium MuJoCo tasks: the behaviour policies of eor's datasets.

`train_online(config, run_dir)` trains one task, saving along the way (every `checkpoint_every` env
steps) a small actor-only policy file for the datasets and a full resumable state (SAC, replay buffer,
RNG streams, progress). A run killed at any time resumes from its last state with identical results:
at each checkpoint the current episode is cut (as a time-limit truncation, so values still bootstrap),
hence a resumed run starts exactly where an uninterrupted one would be. With `checkpoint_every` a
multiple of the 1000-step time limit, HalfCheetah (which never terminates) is never cut.

A finished run can be extended by resuming it with a larger `total_steps` (the replay buffer keeps every
transition, so the result equals a run started with the larger budget).

`python -m agents.online --tasks hopper halfcheetah walker2d --steps 50000` trains the tasks
round-robin, one checkpoint interval at a time, so that an interrupted or time-limited run leaves
every task equally far along (`--max-minutes`). Policies go to `<export>/<task>/actor_<step>.pt`
with an `index.json` of their evaluation returns (the datasets' recipes read it).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from eor_envs.atomic import atomic_write_json

from .common import CSVLogger, ReplayBuffer, derive_seed, limit_threads, load_checkpoint, save_checkpoint
from .sac import SAC, SACConfig

GYM_IDS = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}


@dataclass(frozen=True)
class OnlineConfig:
    task: str
    total_steps: int = 50_000
    warmup_steps: int = 5_000  # uniform random actions before the first update
    checkpoint_every: int = 5_000
    eval_episodes: int = 5
    batch_size: int = 256
    hidden: int = 256
    layers: int = 2  # 2x256, the usual online-SAC size (and a small policy file to ship)
    seed: int = 0

    def __post_init__(self):
        if self.task not in GYM_IDS:
            raise ValueError(f"unknown task {self.task!r}; expected one of {sorted(GYM_IDS)}")
        if self.checkpoint_every < 1 or self.total_steps < 1 or self.warmup_steps < 0:
            raise ValueError(f"invalid OnlineConfig: {self}")
        if self.total_steps % self.checkpoint_every or self.warmup_steps % self.checkpoint_every:
            raise ValueError("total_steps and warmup_steps must be multiples of checkpoint_every")

    @property
    def gym_id(self) -> str:
        return GYM_IDS[self.task]


def actor_policy_file(sac: SAC, config: OnlineConfig, step: int) -> dict:
    """What a shipped policy file holds: the actor's weights and how to rebuild it."""
    return sac.policy_file(task=config.task, gym_id=config.gym_id, step=step)


def evaluate_actor(sac: SAC, gym_id: str, episodes: int, seed: int) -> np.ndarray:
    """Undiscounted returns of the deterministic policy on `episodes` seeded episodes (batched forward)."""
    envs = [gym.make(gym_id) for _ in range(episodes)]
    obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
    returns, alive = np.zeros(episodes), np.ones(episodes, dtype=bool)
    while alive.any():
        acts = sac.act(obs, deterministic=True)
        for i in np.flatnonzero(alive):
            o, r, term, trunc, _ = envs[i].step(acts[i])
            obs[i], returns[i] = o, returns[i] + r
            alive[i] = not (term or trunc)
    for env in envs:
        env.close()
    return returns


class OnlineRun:
    """One task's training run, advanced one checkpoint interval at a time (resumable)."""

    def __init__(self, config: OnlineConfig, run_dir: str | os.PathLike, export_dir: str | os.PathLike):
        self.config = c = config
        self.dir = Path(run_dir) / c.task
        self.export = Path(export_dir) / c.task
        self.state_path = self.dir / "state.pt"
        self.env = gym.make(c.gym_id)
        obs_dim, act_dim = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        self.sac = SAC(SACConfig(obs_dim=obs_dim, act_dim=act_dim, hidden=c.hidden, layers=c.layers,
                                 batch_size=c.batch_size), seed=derive_seed(c.seed, "sac"))
        self.buffer = ReplayBuffer(obs_dim, act_dim, capacity=c.total_steps)
        self.rng = np.random.default_rng(derive_seed(c.seed, "online"))
        self.step = 0
        self.episodes = 0
        self.log = CSVLogger(self.dir / "progress.csv", step_key="step")
        self.index: list[dict] = []
        if self.state_path.is_file():
            self._resume()
        else:
            self.log.start_fresh()

    def _resume(self) -> None:
        state = load_checkpoint(self.state_path)
        # total_steps may grow (extending a finished run); anything else must match.
        saved, mine = dict(state["config"]), asdict(self.config)
        if saved.pop("total_steps") > mine.pop("total_steps") or saved != mine:
            raise ValueError(f"{self.state_path} was written with a different config: {state['config']}")
        self.sac.load_state_dict(state["sac"])
        # The buffer never wraps (capacity = total_steps), so its write position is its size; the saved one
        # reads 0 once the run filled it, which would overwrite the oldest data when a finished run is extended.
        self.buffer.load_state_dict({**state["buffer"], "ptr": state["buffer"]["size"]})
        self.rng.bit_generator.state = state["rng"]
        self.step, self.episodes, self.index = state["step"], state["episodes"], state["index"]
        self.log.resume_from(self.step)

    @property
    def finished(self) -> bool:
        return self.step >= self.config.total_steps

    def train_interval(self) -> dict:
        """Run `checkpoint_every` env steps (one update each after warm-up), then checkpoint."""
        c = self.config
        end = self.step + c.checkpoint_every
        obs, _ = self.env.reset(seed=derive_seed(c.seed, "episode", self.episodes))
        ep_return, ep_returns, t0 = 0.0, [], time.time()
        while self.step < end:
            if self.step < c.warmup_steps:
                act = self.rng.uniform(-1.0, 1.0, size=self.env.action_space.shape).astype(np.float32)
            else:
                act = self.sac.act(obs, deterministic=False)
            nxt, rew, term, trunc, _ = self.env.step(act)
            self.buffer.add(obs[None], act[None], [rew], nxt[None], [float(term)])
            self.step += 1
            ep_return += rew
            if self.step >= c.warmup_steps:
                self.sac.update(self.buffer.sample(c.batch_size, self.rng))
            if term or trunc or self.step == end:  # the cut at `end` is what makes resuming exact
                ep_returns.append(ep_return)
                self.episodes += 1
                ep_return = 0.0
                if self.step < end:
                    obs, _ = self.env.reset(seed=derive_seed(c.seed, "episode", self.episodes))
            else:
                obs = nxt
        eval_seed = derive_seed(c.seed, "eval", self.step) % 2**31
        evals = evaluate_actor(self.sac, c.gym_id, c.eval_episodes, eval_seed)
        row = {"step": self.step, "eval_return": float(evals.mean()), "eval_std": float(evals.std()),
               "train_return": float(np.mean(ep_returns)), "episodes": self.episodes,
               "seconds": round(time.time() - t0, 1), "alpha": float(self.sac.alpha.detach())}
        self._checkpoint(row)
        return row

    def _checkpoint(self, row: dict) -> None:
        name = f"actor_{self.step:07d}.pt"
        save_checkpoint(self.export / name, actor_policy_file(self.sac, self.config, self.step))
        self.index = [e for e in self.index if e["step"] < self.step] + [
            {"step": self.step, "file": name, "eval_return": row["eval_return"], "eval_std": row["eval_std"],
             "eval_episodes": self.config.eval_episodes,
             "random_actions": self.step <= self.config.warmup_steps}]
        self._write_index()
        self.log.log(row)
        save_checkpoint(self.state_path, {
            "config": asdict(self.config), "sac": self.sac.state_dict(), "buffer": self.buffer.state_dict(),
            "rng": self.rng.bit_generator.state, "step": self.step, "episodes": self.episodes,
            "index": self.index})

    def _write_index(self) -> None:
        doc = {"task": self.config.task, "gym_id": self.config.gym_id, "config": asdict(self.config),
               "checkpoints": self.index}
        atomic_write_json(self.export / "index.json", doc, indent=1)


def train_online(config: OnlineConfig, run_dir: str | os.PathLike, export_dir: str | os.PathLike,
                 deadline: float | None = None) -> OnlineRun:
    """Train (or resume) one task until `total_steps` or until `deadline` (a time.time() value)."""
    run = OnlineRun(config, run_dir, export_dir)
    while not run.finished and (deadline is None or time.time() < deadline):
        run.train_interval()
    return run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.online", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(GYM_IDS), choices=list(GYM_IDS))
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--warmup", type=int, default=5_000)
    p.add_argument("--checkpoint-every", type=int, default=5_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--run-dir", default="runs/online")
    p.add_argument("--export", default="datasets/policies")
    p.add_argument("--max-minutes", type=float, default=None, help="stop (resumably) after this long")
    args = p.parse_args(argv)
    limit_threads(1)
    deadline = None if args.max_minutes is None else time.time() + 60 * args.max_minutes
    runs = [OnlineRun(OnlineConfig(task=t, total_steps=args.steps, warmup_steps=args.warmup,
                                   checkpoint_every=args.checkpoint_every, seed=args.seed),
                      args.run_dir, args.export) for t in args.tasks]
    while any(not r.finished for r in runs) and (deadline is None or time.time() < deadline):
        for r in runs:  # round-robin: an early stop leaves every task equally far along
            if not r.finished and (deadline is None or time.time() < deadline):
                row = r.train_interval()
                print(f"{r.config.task:12s} step {row['step']:7d}  eval {row['eval_return']:9.1f} "
                      f"(+-{row['eval_std']:.1f})  train {row['train_return']:9.1f}  {row['seconds']:.0f}s",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
