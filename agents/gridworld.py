"""One grid-world training run of the study: SAC, SAC-OraclePatch or RAVL on k-step rollouts from
mu0 in the TRUE grid-world dynamics (paper sections 5 and 7.1), with the diagnostics of
`agents.gridworld_diagnostics`, resumable from `run_dir/checkpoint.pt`.

Environments: k = 10 is the paper's `eor/GridWorldRollout-v0`; k = 5 is the named variant
`eor/GridWorldRolloutK5-v0` (goal outside the 5-step reach box); other k use the base id with
`rollout_length=k` and are labelled "k=<k>" in every output.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import gymnasium as gym
import numpy as np

import eor_envs  # noqa: F401  (registers the ids)
from eor_envs.atomic import atomic_write_json, read_json
from eor_envs.gridworld.core import GridWorldParams

from .common.checkpoint import remove_outputs, save_checkpoint
from .common.provenance import with_start
from .common.seeding import limit_threads, seed_everything
from .gridworld_diagnostics import GridWorldDiagnostics
from .mbpo import MBPO, MBPOConfig
from .oracle_patch import OraclePatch
from .sac import SAC, SACConfig, corl_options

ENV_IDS = {10: "eor/GridWorldRollout-v0", 5: "eor/GridWorldRolloutK5-v0"}
AGENTS = ("sac", "oracle", "ravl")


@dataclass(frozen=True)
class GridRunSpec:
    """Everything that defines one run (also its directory name via `run_name`)."""

    agent: str = "sac"  # sac | oracle | ravl
    k: int = 5
    num_critics: int = 2
    eta: float = 0.0
    hidden: int = 64
    layers: int = 3
    num_rollouts: int = 50_000
    updates_per_epoch: int = 1000
    buffer_retain_epochs: int = 5
    epochs: int = 40
    seed: int = 0
    target_entropy: float | None = None
    alpha: float | None = None  # None: auto-tuned from 1.0 to the target entropy; a number: fixed alpha
    soft_patch: bool = False  # oracle only: patch the soft (entropy-augmented) value, see agents.oracle_patch
    lr: float = 3e-4
    batch_size: int = 256
    patch_every: int = 0
    diag_every: int = 5
    checkpoint_every: int = 5
    goal: tuple[float, float] = (4.0, 8.0)
    bf16: bool = False  # bf16 autocast of the networks' forward passes
    manual_grad: bool = False  # SACConfig(manual_critic_grad=True): the same losses, hand-derived gradients
    corl: bool = False  # CORL's EDAC details: SACConfig(update_order="alpha-first", corl_init=True)

    def __post_init__(self):
        if self.agent not in AGENTS:
            raise ValueError(f"agent must be one of {AGENTS}, got {self.agent!r}")
        if self.agent == "ravl" and self.num_critics < 2:
            raise ValueError("ravl needs num_critics >= 2")
        if self.soft_patch and self.agent != "oracle":
            raise ValueError("soft_patch applies to the oracle agent only")
        if self.alpha is not None and not self.alpha > 0:
            raise ValueError(f"alpha must be > 0 (or None for auto-tuning), got {self.alpha}")
        if self.diag_every < 0:
            raise ValueError(f"diag_every must be >= 0 (0: off), got {self.diag_every}")
        self.mbpo_config()  # the loop's own checks (epochs, intervals), at construction

    def mbpo_config(self) -> MBPOConfig:
        return MBPOConfig(epochs=self.epochs, num_rollouts=self.num_rollouts, updates_per_epoch=self.updates_per_epoch,
                          buffer_retain_epochs=self.buffer_retain_epochs, patch_every=self.patch_every,
                          checkpoint_every=self.checkpoint_every)

    @property
    def env_id(self) -> str:
        return ENV_IDS.get(self.k, "eor/GridWorldRollout-v0")

    @property
    def env_kwargs(self) -> dict:
        """What `gym.make(env_id, **env_kwargs)` needs beyond the id: a k without a registered variant, another
        goal. Recorded beside env_id, which alone would hide them."""
        kwargs = {} if self.k in ENV_IDS else {"rollout_length": self.k}
        if self.goal != _DEFAULTS["goal"]:
            kwargs["goal"] = self.goal
        return kwargs

    def variant_tags(self) -> list[tuple[str, str]]:
        """(run-name suffix, table label suffix) for each field away from the study's defaults."""
        tags = []
        if self.target_entropy is not None:
            tags.append((f"_te{self.target_entropy:g}", f" te{self.target_entropy:g}"))
        if self.alpha is not None:
            tags.append((f"_a{self.alpha:g}", f" alpha={self.alpha:g} fixed"))
        if self.soft_patch:
            tags.append(("_psoft", " soft patch"))
        if self.buffer_retain_epochs != _DEFAULTS["buffer_retain_epochs"]:
            tags.append((f"_ret{self.buffer_retain_epochs}", f" retain {self.buffer_retain_epochs}"))
        if self.goal != _DEFAULTS["goal"]:
            tags.append((f"_g{self.goal[0]:g},{self.goal[1]:g}", f" goal({self.goal[0]:g},{self.goal[1]:g})"))
        if self.bf16:
            tags.append(("_bf16", " bf16"))
        if self.manual_grad:
            tags.append(("_mg", " manual grad"))
        if self.corl:
            tags.append(("_corl", " CORL order+init"))
        # Not varied by the study so far, but they change training: a run that varies them needs its own dir.
        if self.layers != _DEFAULTS["layers"]:
            tags.append((f"_L{self.layers}", f" {self.layers} layers"))
        if self.lr != _DEFAULTS["lr"]:
            tags.append((f"_lr{self.lr:g}", f" lr {self.lr:g}"))
        if self.batch_size != _DEFAULTS["batch_size"]:
            tags.append((f"_b{self.batch_size}", f" batch {self.batch_size}"))
        if self.patch_every:
            tags.append((f"_pe{self.patch_every}", f" patch every {self.patch_every}"))
        return tags

    @property
    def run_name(self) -> str:
        name = f"{self.agent}_k{self.k}_N{self.num_critics}_eta{self.eta:g}_w{self.hidden}_r{self.num_rollouts}" \
               f"_G{self.updates_per_epoch}_s{self.seed}"
        return name + "".join(n for n, _ in self.variant_tags())

    @classmethod
    def from_json(cls, d: dict) -> GridRunSpec:
        """The spec from a run's spec.json (which also holds label, env_id, env_kwargs and device)."""
        names = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in names}
        if "goal" in kw:
            kw["goal"] = tuple(kw["goal"])
        return cls(**kw)

    @property
    def label(self) -> str:
        base = {"sac": "SAC", "oracle": "SAC-OraclePatch", "ravl": f"RAVL (N={self.num_critics}, eta={self.eta:g})"}
        label = base[self.agent]
        if self.agent != "ravl" and (self.num_critics, self.eta) != (2, 0):  # not table 8's SAC: say so
            label += f" (N={self.num_critics}, eta={self.eta:g})"
        return f"{label} [k={self.k}]"


# The field defaults are the study's defaults: a run away from them gets a name tag (`variant_tags`).
_DEFAULTS = {f.name: f.default for f in fields(GridRunSpec)}


def make_env(spec: GridRunSpec):
    return gym.make_vec(spec.env_id, num_envs=spec.num_rollouts, vectorization_mode="vector_entry_point",
                        **spec.env_kwargs)


def sac_config_for(spec: GridRunSpec, device: str = "cpu") -> SACConfig:
    """The learner of `spec`; bf16 comes from the spec alone, so the run's name and spec.json say it."""
    return SACConfig(obs_dim=2, act_dim=2, num_critics=spec.num_critics, eta=spec.eta, hidden=spec.hidden,
                     layers=spec.layers, lr=spec.lr, batch_size=spec.batch_size, target_entropy=spec.target_entropy,
                     init_alpha=1.0 if spec.alpha is None else spec.alpha, auto_alpha=spec.alpha is None,
                     device=device, autocast_bf16=spec.bf16, manual_critic_grad=spec.manual_grad,
                     **corl_options(spec.corl))


def run_gridworld(spec: GridRunSpec, out_dir: str | Path, device: str = "cpu", resume: bool = True,
                  show_progress: bool = False, threads: int = 1) -> Path:
    """Train one run into `out_dir/<run_name>/` (metrics.csv, history.pt, spec.json, and policy.pt: the final
    actor alone, for `eor evaluate`, since checkpoint.pt holds the whole buffer). Returns that dir."""
    limit_threads(threads)
    seed_everything(spec.seed)
    run_dir = Path(out_dir) / spec.run_name
    # Everything is built before anything is written: a spec the env or the agent refuses leaves no directory.
    env = make_env(spec)
    params = GridWorldParams(goal=spec.goal)
    agent = SAC(sac_config_for(spec, device), seed=spec.seed)
    hook = OraclePatch(params, spec.k, soft=spec.soft_patch) if spec.agent == "oracle" else None
    trainer = MBPO(agent, env, spec.mbpo_config(), seed=spec.seed, patch_hook=hook, batch_size=spec.batch_size,
                   device=device)
    diag = GridWorldDiagnostics(params, spec.k, seed=spec.seed, every=spec.diag_every)
    run_dir.mkdir(parents=True, exist_ok=True)
    # device and threads are how the run was computed, not what it is (a run resumed with other ones continues):
    # kept beside the spec, since thread counts can change RAVL's last bits. `device`/`threads` are the latest
    # start's; `computed_with` lists every (device, threads, code, cpu) the run's epochs were computed with.
    earlier = _computed_with(run_dir / "spec.json") if resume and (run_dir / "checkpoint.pt").is_file() else []
    computed_with = with_start(earlier, device, threads)  # with the code and the CPU (agents.common.provenance)

    def on_start(_trainer):
        # Only once the checkpoint has loaded (a damaged one stops the run before this): a finished run's final
        # files go (written again at the end, history.pt last, which marks the run finished), so a run continued
        # to more epochs, or started over, is never taken for finished; then this start's spec.json.
        remove_outputs(run_dir, "history.pt", "policy.pt", "critics.pt")
        atomic_write_json(run_dir / "spec.json", {**asdict(spec), "label": spec.label, "env_id": spec.env_id,
                                                  "env_kwargs": spec.env_kwargs, "device": device, "threads": threads,
                                                  "computed_with": computed_with}, indent=1)

    t0, c0 = time.time(), time.process_time()

    def on_epoch(tr, row):
        out = diag(tr, row)
        # wall time depends on how busy a shared machine is; CPU time of this process does much less.
        out["wall_s"] = time.time() - t0
        out["cpu_s"] = time.process_time() - c0
        if show_progress:
            print(f"[{spec.run_name}] epoch {row['epoch']}: return {out['return_mean']:.2f} "
                  f"meanQ {out['q_mean']:.1f} edge {out['edge_share_buffer']:.4f} "
                  f"final ({out['final_x']:.1f},{out['final_y']:.1f}) alpha {row['alpha']:.3g}", flush=True)
        return out

    # The diagnostics' history and RNG are checkpointed with the run, so a resumed run is identical.
    extra: dict = {}
    state_holder = _DiagState(diag, extra)
    trainer.run(run_dir, on_epoch=state_holder.wrap(on_epoch), resume=resume, extra_state=extra, on_start=on_start)
    state_holder.sync()
    save_checkpoint(run_dir / "policy.pt", agent.policy_file(gym_id=spec.env_id, env_kwargs=spec.env_kwargs,
                                                             epoch=trainer.epoch, run=spec.run_name))
    # The final critics without the buffer (checkpoint.pt is ~100 MB): `--probe` on an archived run reads these.
    save_checkpoint(run_dir / "critics.pt", agent.networks_file(epoch=trainer.epoch, run=spec.run_name))
    save_checkpoint(run_dir / "history.pt", {"history": diag.history, "spec": asdict(spec),
                                             "final_policy": policy_grid(agent)})
    return run_dir


def _computed_with(path: Path) -> list[dict]:
    """The (device, threads) pairs an earlier start recorded in spec.json (older files: their one pair)."""
    try:
        old = read_json(path)
    except (OSError, ValueError):
        return []
    if "computed_with" in old:
        return list(old["computed_with"])
    return [{"device": old["device"], "threads": old["threads"]}] if "threads" in old and "device" in old else []


class _DiagState:
    """Keeps the diagnostics' RNG and history inside MBPO's checkpointed `extra_state` dict."""

    def __init__(self, diag: GridWorldDiagnostics, extra: dict):
        self.diag, self.extra, self.loaded = diag, extra, False

    def sync(self) -> None:
        if not self.loaded and "diag_rng" in self.extra:  # resumed: restore before the first new epoch
            self.diag.rng.bit_generator.state = self.extra["diag_rng"]
            self.diag.history = self.extra["diag_history"]
        self.loaded = True
        self.extra["diag_rng"] = self.diag.rng.bit_generator.state
        self.extra["diag_history"] = self.diag.history

    def wrap(self, fn):
        def inner(tr, row):
            if not self.loaded:
                self.sync()
            out = fn(tr, row)
            self.extra["diag_rng"] = self.diag.rng.bit_generator.state
            return out
        return inner


def policy_grid(agent, lim: float = 14.0, n: int = 15) -> dict[str, np.ndarray]:
    """The deterministic policy on an n x n grid over [-lim, lim]^2 (the quiver plots)."""
    xs = np.linspace(-lim, lim, n)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return {"points": pts, "actions": agent.act(pts)}
