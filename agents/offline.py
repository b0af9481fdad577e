"""Offline agents on eor's MuJoCo datasets: `eor train ALGO --dataset ID` (the paper's table 8 setups).

| algo   | dynamics                      | agent                        | defaults (override by flags)          |
|--------|-------------------------------|------------------------------|---------------------------------------|
| ravl   | learned ensemble, no penalty  | EDAC (N critics, eta)        | N, eta, k, r of the paper's table 5   |
| mopo   | learned ensemble, MOPO penalty| SAC (N = 2)                  | k = 5, r = 0.05, lambda = 1           |
| mbpo   | learned ensemble, no penalty  | SAC (N = 2)                  | k = 5, r = 0.05                       |
| oracle | true MuJoCo simulator         | SAC (N = 2)                  | k = 5, r = 0.05 (table 1's "Oracle")  |
| edac   | none (model-free)             | EDAC                         | N = 10, eta = 1                       |
| sac-n  | none (model-free)             | SAC-N                        | N = 10                                |
| bc     | none (model-free)             | behaviour cloning (agents.bc)| -                                     |

Every algorithm runs through the one loop of `agents.mbpo` (model-free ones with `env=None` and
r = 1) and reaches the dynamics only through the registered envs (`eor/<Task>Model-v0`,
`eor/<Task>Oracle-v0`) and the data only through `eor_envs.data.load_transitions`, as a third party
would. Table 6's fixed values apply (50,000 rollouts per epoch, 5-epoch buffer, lr 3e-4, batch
256); its 3,000 epochs of 1,000 updates are a GPU-day per run, so the default here is 50 epochs and
every result must state its budget. Departures: MOPO's and MBPO's per-dataset k and lambda (MOPO's
own tables) are not built in, nor the Oracle's (table 1's Oracle is MOPO with the true dynamics): k = 5,
r = 0.05 and lambda = 1 everywhere unless given; random datasets, absent
from table 5, use RAVL's most common setting there (N = 10, eta = 1, k = 5, r = 0.05).

A run lives in `<out>/<run_name>/` (spec.json, metrics.csv, checkpoint.pt, policy.pt, critics.pt) and resumes
from its checkpoint; a finished run is extended by asking for more epochs.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from eor_envs.atomic import read_json
from eor_envs.evaluation import MAX_SEED, MAX_SYNC_ENVS

ALGOS = ("ravl", "mopo", "mbpo", "oracle", "edac", "sac-n", "bc")
MODEL_BASED = ("ravl", "mopo", "mbpo", "oracle")
TASK_PREFIX = {"hopper": "Hopper", "halfcheetah": "HalfCheetah", "walker2d": "Walker2d"}

# The paper's table 5: (task, dataset) -> (N critics, eta, rollout length k, real ratio r).
TABLE5 = {("halfcheetah", "medium"): (10, 1.0, 5, 0.05), ("halfcheetah", "mixed"): (10, 100.0, 5, 0.05),
          ("halfcheetah", "medexp"): (10, 1.0, 5, 0.5), ("hopper", "medium"): (50, 100.0, 1, 0.5),
          ("hopper", "mixed"): (50, 10.0, 1, 0.5), ("hopper", "medexp"): (50, 100.0, 1, 0.5),
          ("walker2d", "medium"): (10, 10.0, 1, 0.5), ("walker2d", "mixed"): (10, 1.0, 5, 0.05),
          ("walker2d", "medexp"): (10, 1.0, 1, 0.5)}
RAVL_FALLBACK = (10, 1.0, 5, 0.05)


@dataclass(frozen=True)
class OfflineSpec:
    """One training run. `None` fields take the algorithm's default (see `hyperparameters`)."""

    algo: str
    dataset_id: str
    seed: int = 0
    epochs: int = 50
    updates_per_epoch: int = 1000
    num_rollouts: int = 50_000
    rollout_length: int | None = None
    real_ratio: float | None = None
    num_critics: int | None = None
    eta: float | None = None
    penalty_coef: float | None = None  # MOPO's lambda
    model_path: str | None = None  # a learned model other than the dataset's shipped one
    hidden: int = 256
    buffer_retain_epochs: int = 5
    eval_every: int = 5
    eval_episodes: int = 10
    checkpoint_every: int = 5
    # At each evaluation, the critic's min-Q against the true value of the policy at this many dataset
    # states (`agents.offline_probe`; 0: off). A diagnostic: it changes nothing in training.
    probe_starts: int = 200
    probe_horizon: int = 500
    # SACConfig(manual_critic_grad=True): the same losses with hand-derived gradients (~1.4-1.5x faster updates at
    # N = 10, width 256; agents/common/critic_grads.py). Off by default: the runs in docs/ used autograd.
    manual_grad: bool = False
    corl: bool = False  # CORL's EDAC details: SACConfig(update_order="alpha-first", corl_init=True)

    def __post_init__(self):
        from eor_envs.data.ids import parse_dataset_id

        if self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; known: {', '.join(ALGOS)}")
        task, _ = parse_dataset_id(self.dataset_id)  # ValueError naming the known ids
        if task not in TASK_PREFIX:
            raise ValueError(f"eor train is for the MuJoCo datasets; {self.dataset_id} is a {task} dataset "
                             "(the grid world has `eor reproduce gridworld`)")
        model_based = self.algo in MODEL_BASED
        given = {f: getattr(self, f) for f in ("rollout_length", "real_ratio") if getattr(self, f) is not None}
        if given and not model_based:
            raise ValueError(f"{self.algo} is model-free (no rollouts): {', '.join(given)} not applicable")
        if self.penalty_coef is not None and self.algo != "mopo":
            raise ValueError(f"penalty_coef (MOPO's lambda) applies to mopo only, not {self.algo}")
        if self.model_path is not None and self.algo not in ("ravl", "mopo", "mbpo"):
            raise ValueError(f"model_path applies to the learned-model algorithms, not {self.algo}")
        critic_settings = (self.num_critics is not None, self.eta is not None, self.manual_grad, self.corl)
        if any(critic_settings) and self.algo == "bc":
            raise ValueError("bc has no critics: num_critics, eta, manual_grad and corl do not apply")
        ints = ("epochs", "updates_per_epoch", "num_rollouts", "hidden", "buffer_retain_epochs", "eval_every",
                "eval_episodes", "checkpoint_every", "probe_horizon")
        bad = [f for f in ints if getattr(self, f) < 1] + (["probe_starts"] if self.probe_starts < 0 else [])
        if bad or (self.rollout_length is not None and self.rollout_length < 1):
            raise ValueError(f"must be >= 1 (probe_starts >= 0): {', '.join(bad) or 'rollout_length'}")
        # Checked here, not at the first evaluation (after eval_every epochs, before any checkpoint, so lost):
        # every evaluation is reset with the run's seed, on one Hopper-v5 env per episode.
        integer = isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)
        if not integer or not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"seed must be an integer in [0, {MAX_SEED}] (evaluate's seeds), got {self.seed!r}")
        if self.eval_episodes > MAX_SYNC_ENVS:
            raise ValueError(f"eval_episodes must be <= {MAX_SYNC_ENVS} (one evaluation env each), got "
                             f"{self.eval_episodes}")
        if self.real_ratio is not None and not 0.0 <= self.real_ratio <= 1.0:
            raise ValueError(f"real_ratio must be in [0, 1], got {self.real_ratio}")
        for name in ("eta", "penalty_coef"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v}")
        if not model_based and self.num_rollouts != OfflineSpec.num_rollouts:
            raise ValueError(f"{self.algo} is model-free (no rollouts): num_rollouts not applicable")
        k = self.hyperparameters()["rollout_length"]
        if self.probe_starts > 0 and k is not None and k >= self.probe_horizon:
            raise ValueError(f"the probe's horizon ({self.probe_horizon}) must exceed the rollout length ({k})")
        hp = self.hyperparameters()
        if self.algo == "sac-n" and hp["eta"]:  # its name would file an EDAC run under SAC-N
            raise ValueError(f"sac-n has no diversity term (eta 0); eta {hp['eta']:g} makes it EDAC: use edac")
        if self.algo == "edac" and not hp["eta"]:  # the same the other way: an SAC-N run filed under EDAC
            raise ValueError("edac with eta 0 has no diversity term, which makes it SAC-N: use sac-n")
        if hp["eta"] and hp["num_critics"] is not None and hp["num_critics"] < 2:  # before any data is loaded
            raise ValueError(f"{self.algo}'s diversity term (eta {hp['eta']:g}) needs num_critics >= 2, got "
                             f"{hp['num_critics']}")
        # A value given equal to the algorithm's default is the default: one run directory per setting.
        for name, default in self._default_hyperparameters().items():
            if getattr(self, name) is not None and getattr(self, name) == default:
                object.__setattr__(self, name, None)

    @property
    def task(self) -> str:
        return self.dataset_id.split("/")[1]

    def _default_hyperparameters(self) -> dict:
        """The algorithm's defaults of the `None`-able settings on this dataset (table 5 for RAVL)."""
        from eor_envs.data.ids import parse_dataset_id

        task, kind = parse_dataset_id(self.dataset_id)
        n, eta, k, r = {"ravl": TABLE5.get((task, kind), RAVL_FALLBACK), "edac": (10, 1.0, None, 1.0),
                        "sac-n": (10, 0.0, None, 1.0), "bc": (None, None, None, 1.0)}.get(self.algo, (2, 0.0, 5, 0.05))
        return {"num_critics": n, "eta": eta, "rollout_length": k, "real_ratio": r,
                "penalty_coef": 1.0 if self.algo == "mopo" else None}

    def hyperparameters(self) -> dict:
        """The effective settings: dynamics, N, eta, k, r and lambda after the algorithm's defaults."""
        hp = {name: default if getattr(self, name) is None else getattr(self, name)
              for name, default in self._default_hyperparameters().items()}
        dynamics = {"oracle": "true", "ravl": "model", "mopo": "model", "mbpo": "model"}.get(self.algo, "none")
        return {"dynamics": dynamics, **hp, "penalty": "mopo" if self.algo == "mopo" else None}

    @property
    def run_name(self) -> str:
        """`<algo>_<task>-<dataset>_s<seed>`, plus a tag per setting that differs from the defaults (as the
        grid world's `_w256_G1000`; not epochs, so that asking for more epochs extends a run)."""
        name = f"{self.algo}_{self.dataset_id.split('/', 1)[1].replace('/', '-')}_s{self.seed}"
        default = OfflineSpec(self.algo, self.dataset_id)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _RUN_TAGS and v != getattr(default, f.name):
                name += f"_{_RUN_TAGS[f.name]}{Path(v).stem if f.name == 'model_path' else v}"
        return name + ("_mg" if self.manual_grad else "") + ("_corl" if self.corl else "")


# Settings that name a run (what differs from the defaults), with their tags.
_RUN_TAGS = {"updates_per_epoch": "G", "num_rollouts": "r", "rollout_length": "k", "real_ratio": "rr",
             "num_critics": "N", "eta": "eta", "penalty_coef": "lam", "model_path": "model-", "hidden": "w",
             "buffer_retain_epochs": "ret"}


def _dynamics_env(spec: OfflineSpec, hp: dict):
    import gymnasium as gym

    import eor_envs  # noqa: F401  (registers the ids)

    prefix = TASK_PREFIX[spec.task]
    if hp["dynamics"] == "none":
        return None
    if hp["dynamics"] == "true":
        return gym.make_vec(f"eor/{prefix}Oracle-v0", num_envs=spec.num_rollouts, dataset_id=spec.dataset_id,
                            rollout_length=hp["rollout_length"])
    return gym.make_vec(f"eor/{prefix}Model-v0", num_envs=spec.num_rollouts, dataset_id=spec.dataset_id,
                        model_path=spec.model_path, rollout_length=hp["rollout_length"], penalty=hp["penalty"],
                        penalty_coef=hp["penalty_coef"])


def _agent(spec: OfflineSpec, hp: dict, obs_dim: int, act_dim: int, device: str):
    if spec.algo == "bc":
        from .bc import BC, BCConfig
        return BC(BCConfig(obs_dim=obs_dim, act_dim=act_dim, hidden=spec.hidden, device=device), seed=spec.seed)
    from .sac import SAC, SACConfig, corl_options
    return SAC(SACConfig(obs_dim=obs_dim, act_dim=act_dim, num_critics=hp["num_critics"], eta=hp["eta"],
                         hidden=spec.hidden, device=device, manual_critic_grad=spec.manual_grad,
                         **corl_options(spec.corl)),
               seed=spec.seed)


def _check_resumable(run_dir: Path, spec: OfflineSpec) -> None:
    """Refuse to continue a run directory made with other settings (only `epochs` may grow)."""
    path = run_dir / "spec.json"
    if not (run_dir / "checkpoint.pt").is_file():
        return
    try:
        old = read_json(path)
        if not isinstance(old, dict):
            raise ValueError(f"it holds a {type(old).__name__}, not a run's spec")
    except (OSError, ValueError) as err:
        raise ValueError(f"{run_dir} has a checkpoint but no readable spec.json ({err}): what it trained is "
                         "unknown; use another --out or --no-resume") from None
    same = ("epochs", "eval_every", "eval_episodes", "checkpoint_every", "probe_starts", "probe_horizon")
    defaults = {f.name: f.default for f in fields(OfflineSpec)}  # a field added since the run was made
    try:  # through the spec, so that a value given equal to its default compares as the default
        old = asdict(OfflineSpec(**{k: old.get(k, v) for k, v in defaults.items() if k not in ("algo", "dataset_id")},
                                 algo=old["algo"], dataset_id=old["dataset_id"]))
    except (KeyError, TypeError, ValueError):
        pass
    diff = [k for k, v in asdict(spec).items() if k not in same and old.get(k, defaults.get(k)) != v]
    if diff:
        raise ValueError(f"{run_dir} holds a run with other settings ({', '.join(diff)}); "
                         "use another --out or --no-resume")


def _model_sha256(env) -> str | None:
    """The learned model file's checksum (None for the oracle and model-free runs)."""
    from eor_envs.data.manifest import file_sha256

    path = getattr(getattr(env, "unwrapped", env), "model_path", None) if env is not None else None
    return None if path is None else file_sha256(Path(path))


def train_offline(spec: OfflineSpec, out_dir: str | Path = "runs/offline", device: str = "cpu",
                  resume: bool = True, threads: int = 1, show_progress: bool = False) -> Path:
    """Train `spec` into `out_dir/<run_name>/`; returns that directory. The policy (`policy.pt`, an
    'eor-actor-v1' file) is evaluated on the real -v5 env every `eval_every` epochs and at the end."""
    from eor_envs.atomic import atomic_write_json
    from eor_envs.data import load_transitions
    from eor_envs.evaluation import eval_env_for_dataset, evaluate
    from eor_envs.fingerprint import compare_fingerprints
    from eor_envs.learned.datasets import transitions_content

    from .common.checkpoint import remove_outputs, save_checkpoint
    from .common.provenance import with_start
    from .common.seeding import limit_threads, seed_everything
    from .gridworld_diagnostics import DIAG_COLUMNS
    from .mbpo import MBPO, MBPOConfig
    from .offline_probe import probe_agent, probe_buffer

    limit_threads(threads)
    seed_everything(spec.seed)
    hp = spec.hyperparameters()
    run_dir = Path(out_dir) / spec.run_name
    if resume:
        _check_resumable(run_dir, spec)
    tr = load_transitions(spec.dataset_id)
    offline = {"obs": tr["observations"], "act": tr["actions"], "rew": tr["rewards"],
               "next_obs": tr["next_observations"], "done": tr["terminals"]}
    env = _dynamics_env(spec, hp)
    agent = _agent(spec, hp, tr["observations"].shape[1], tr["actions"].shape[1], device)
    cfg = MBPOConfig(epochs=spec.epochs, num_rollouts=spec.num_rollouts, updates_per_epoch=spec.updates_per_epoch,
                     buffer_retain_epochs=spec.buffer_retain_epochs, real_ratio=hp["real_ratio"],
                     checkpoint_every=spec.checkpoint_every)
    trainer = MBPO(agent, env, cfg, seed=spec.seed, offline=offline, device=device)
    model_sha = _model_sha256(env)
    # the run this one continues (a run started over continues none)
    old = read_json(run_dir / "spec.json") if resume and (run_dir / "checkpoint.pt").is_file() else {}
    old_sha = old.get("model_sha256")
    if old_sha is not None and old_sha != model_sha:  # e.g. the shipped model retrained in place
        raise ValueError(f"{run_dir} was trained in another learned model (sha256 {old_sha[:12]}..., now "
                         f"{(model_sha or 'none')[:12]}...); use another --out or --no-resume")
    # The data it trains on, up to CPU rounding (a dataset rebuilt on another CPU kind continues the run; other
    # data does not). Runs made before this was recorded have none to compare.
    content = transitions_content(tr)
    if isinstance(old.get("dataset_content"), dict):
        try:
            problems = compare_fingerprints(old["dataset_content"], content, spec.dataset_id)
        except (KeyError, TypeError, ValueError) as err:
            problems = [f"its spec.json's dataset_content is malformed ({err!r})"]
        if problems:
            raise ValueError(f"{run_dir} was trained on other data than {spec.dataset_id} holds now: "
                             f"{'; '.join(problems)}; rebuild the dataset it used, or use another --out or --no-resume")
    # how each start computed it: device, threads, code, CPU (agents.common.provenance)
    meta = {**asdict(spec), "hyperparameters": hp, "eval_env": eval_env_for_dataset(spec.dataset_id), "device": device,
            "model_sha256": model_sha, "dataset_content": content,
            "computed_with": with_start(old.get("computed_with", []), device, threads)}

    def on_start(trainer_):  # once the checkpoint has loaded: a damaged one leaves the run's files as they were
        # A finished run's final files go when it starts over (MBPO drops checkpoint and metrics) or is extended,
        # as the grid world's do: a run killed on its way to more epochs leaves no older policy.pt beside them.
        if not resume or trainer_.epoch < spec.epochs:
            remove_outputs(run_dir, "policy.pt", "critics.pt")
        atomic_write_json(run_dir / "spec.json", meta, indent=1)

    run_dir.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.time(), time.process_time()

    def on_epoch(tr_, row):
        out = {"score": float("nan"), "return_mean": float("nan")}
        probing = spec.probe_starts > 0 and spec.algo != "bc"
        if probing:
            k = hp["rollout_length"]  # None for the model-free algorithms: no rollout-end states
            cols = ("probe_q", "probe_true", "probe_steps") + (("probe_q_k", "probe_true_k", "probe_alive_k",
                                                                 "edge_share_buffer", *DIAG_COLUMNS)
                                                                if k is not None else ())
            out.update(dict.fromkeys(cols, float("nan")))
        if row["epoch"] % spec.eval_every == 0 or row["epoch"] == spec.epochs:
            res = evaluate(agent, dataset_id=spec.dataset_id, episodes=spec.eval_episodes, seeds=(spec.seed,))
            out = {"score": float(res.seed_means[0]), "return_mean": float(res.returns.mean())}
            if probing:
                p = probe_agent(agent, spec.dataset_id, spec.probe_starts, spec.probe_horizon, seed=spec.seed,
                                rollout_length=k)
                out.update(probe_q=p["q_estimate_mean"], probe_true=p["true_value_mean"],
                           probe_steps=p["steps_survived_mean"])
                if k is not None:
                    out.update(probe_q_k=p["q_estimate_k_mean"], probe_true_k=p["true_value_k_mean"],
                               probe_alive_k=p["alive_at_k"])
                    pb = probe_buffer(agent, tr_.buffer.arrays(), spec.dataset_id, spec.probe_starts,
                                      spec.probe_horizon, seed=spec.seed)
                    out.update({c: pb[c] for c in ("edge_share_buffer", *DIAG_COLUMNS)})  # `--probe` adds errors' SEs
        out.update(collect_s=tr_.last_collect_s, wall_s=time.time() - t0, cpu_s=time.process_time() - c0)
        if show_progress:
            shown = {k: row[k] for k in ("q_mean", "bc_loss", "alpha", "rollout_reward_mean") if k in row}
            shown.update({k: out[k] for k in ("probe_q", "probe_true") if k in out and not math.isnan(out[k])})
            print(f"[{spec.run_name}] epoch {row['epoch']}: score {out['score']:.1f} "
                  + " ".join(f"{k} {v:.3g}" for k, v in shown.items()), flush=True)
        return out

    try:
        trainer.run(run_dir, on_epoch=on_epoch, resume=resume, on_start=on_start)
    finally:
        if env is not None:
            env.close()
    save_checkpoint(run_dir / "policy.pt", agent.policy_file(gym_id=meta["eval_env"], dataset_id=spec.dataset_id,
                                                             algo=spec.algo, epoch=trainer.epoch, run=spec.run_name))
    if spec.algo != "bc":  # the final networks without the buffer: what an archived run keeps for `--probe`
        save_checkpoint(run_dir / "critics.pt", agent.networks_file(epoch=trainer.epoch, run=spec.run_name))
    return run_dir


def final_scores(run_dir: str | Path) -> np.ndarray:
    """The evaluation scores logged in a run's metrics.csv (one per evaluated epoch)."""
    import csv

    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        vals = [float(r["score"]) for r in csv.DictReader(f)]
    return np.array([v for v in vals if not math.isnan(v)])
