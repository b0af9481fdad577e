"""Evaluate any policy on an eor evaluation environment, the same way every time.

`evaluate(policy, env_id, dataset_id=None, episodes=10, seeds=(0,))` runs `episodes` episodes per
evaluation seed in a Gymnasium vector env of the *real* environment (`eor/GridWorld-v0`, `Hopper-v5`
...; never a k-step rollout or learned-model env) and returns the raw undiscounted return of every
episode plus D4RL-style normalized scores, 100 * (R - ref_min) / (ref_max - ref_min), with the grid
world's closed-form constants or the dataset's Minari `ref_min_score` / `ref_max_score`.

Seeding: episode j of evaluation seed s is reset with seed `s * EPISODE_SEED_STRIDE + j`. Episodes
run in waves of `num_envs`; a wave is reset with the seed of its first episode, and Gymnasium's vector
convention gives sub-env i that seed + i (sync MuJoCo envs: exactly the per-episode seed). The grid
world's native vector env draws a whole wave from one generator. Either way a result is a deterministic
function of (policy, seeds, episodes, num_envs), and not of less: a torch policy's batched matmuls round
differently at another batch size, which chaotic MuJoCo episodes amplify (the shipped HalfCheetah actor:
returns ~100 apart at num_envs 1 and 3). num_envs defaults to `episodes` and is recorded
(at most 1,000 separate envs, MAX_SYNC_ENVS, for envs without a native vector form).

This module imports no torch: torch is loaded only to read an eor agent checkpoint.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .atomic import atomic_write_json, check_output_path
from .policy_forms import (  # noqa: F401 (re-exported: `from eor_envs.evaluation import as_policy` etc.)
    Policy,
    as_policy,
    checked_actions,
    load_agent_checkpoint,
    resolve_attr,
    warn_if_other_env,
)

GRIDWORLD_ENV_ID = "eor/GridWorld-v0"
EPISODE_SEED_STRIDE = 1_000_000  # episode j of seed s is reset with s * stride + j
MAX_EPISODES = 100_000
MAX_SEED = 2**31 - 1 - EPISODE_SEED_STRIDE  # evaluation seeds fit an int32 (episode seeds, s * stride + j, need not)
DATASET_ID = re.compile(r"eor/[a-z0-9]+/[a-z0-9]+(-[a-z0-9]+)*-v[0-9]+")  # Minari: namespace/env/name-vN

# ----------------------------------------------------------------------------- reference scores
def eval_env_for_dataset(dataset_id: str) -> str:
    """The evaluation env id of an eor dataset id ("eor/hopper/medium-v0" -> "Hopper-v5")."""
    if not isinstance(dataset_id, str) or not DATASET_ID.fullmatch(dataset_id):
        raise ValueError(f"dataset_id must look like 'eor/<task>/<name>-v<k>', got {dataset_id!r}")
    from .data.ids import parse_dataset_id
    parse_dataset_id(dataset_id)  # a made-up id would otherwise be recorded in the result (grid world) as if real
    if dataset_id.startswith("eor/gridworld/"):
        return GRIDWORLD_ENV_ID
    from .mujoco.evaluation_env import eval_env_id  # the oracle engineer's mapping is the authority
    return eval_env_id(dataset_id)


def dataset_reference_scores(dataset_id: str) -> tuple[float, float]:
    """(ref_min_score, ref_max_score) from the Minari metadata of a dataset under the eor dataset root."""
    from minari.dataset.minari_storage import MinariStorage  # reads metadata.json only, no HDF5

    from .data import dataset_root
    data_path = dataset_root() / dataset_id / "data"
    try:
        metadata = MinariStorage.read_raw_metadata(data_path)
    except ValueError as err:
        raise ValueError(f"cannot read the reference scores of dataset {dataset_id!r}: {err} "
                         f"(build it with `eor datasets build {dataset_id}`, or set MINARI_DATASETS_PATH)") from err
    lo, hi = metadata.get("ref_min_score"), metadata.get("ref_max_score")
    if (not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (lo, hi))
            or not np.isfinite([lo, hi]).all() or not hi > lo):
        raise ValueError(f"dataset {dataset_id!r} has no usable ref_min_score/ref_max_score "
                         f"(got {lo!r}, {hi!r})")
    return float(lo), float(hi)


def reference_scores(env_id: str, dataset_id: str | None) -> tuple[float, float] | None:
    """(min, max) that normalize returns on `env_id`: the grid world's constants; else the dataset's Minari
    metadata where it is built on this machine, else the task's shipped reference scores
    (`eor_envs.data.reference`, the ones every build of that task's datasets stores), so that scoring a
    policy needs no dataset; None without a dataset id; ValueError when neither is available."""
    if env_id == GRIDWORLD_ENV_ID:
        from .gridworld.values import OPTIMAL_RETURN, RANDOM_RETURN
        return RANDOM_RETURN, OPTIMAL_RETURN
    if dataset_id is None:
        return None
    try:
        return dataset_reference_scores(dataset_id)
    except ValueError as err:
        missing = err
    try:
        from .data.reference import reference_scores as shipped_reference_scores
        return shipped_reference_scores(dataset_id)
    except (ImportError, OSError, ValueError, KeyError) as err:
        raise ValueError(f"{missing}; no shipped reference scores either ({err})") from err


def normalize(returns, ref: tuple[float, float]) -> np.ndarray:
    """D4RL normalization, 100 * (R - ref_min) / (ref_max - ref_min)."""
    lo, hi = ref
    return 100.0 * (np.asarray(returns, dtype=np.float64) - lo) / (hi - lo)


def check_env_and_dataset(env_id: str | None, dataset_id: str | None) -> str:
    """Resolve and check the evaluation env id; return it. Training envs are refused."""
    if env_id is None:
        if dataset_id is None:
            raise ValueError("give env_id, dataset_id or both")
        return eval_env_for_dataset(dataset_id)
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env_id must be a non-empty string, got {env_id!r}")
    from .mujoco.tasks import TASKS

    real = (GRIDWORLD_ENV_ID, *(t.gym_id for t in TASKS.values()))
    if env_id not in real:
        import gymnasium as gym

        if env_id.startswith("eor/") and env_id in gym.registry:
            raise ValueError(f"{env_id!r} is a training env (k-step rollouts or a learned model); evaluation "
                             f"always runs on the real env: one of {', '.join(real)}")
        known = "" if env_id in gym.registry else "unknown env id "
        raise ValueError(f"{known}{env_id!r}: eor evaluates on its suite's real envs only, one of "
                         f"{', '.join(real)} (scores on other envs could not be normalized or compared)")
    if dataset_id is not None and eval_env_for_dataset(dataset_id) != env_id:
        raise ValueError(f"dataset {dataset_id!r} is evaluated on {eval_env_for_dataset(dataset_id)!r}, "
                         f"not {env_id!r}")
    return env_id


# ----------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class EvaluationResult:
    """Raw returns [len(seeds), episodes] and normalized scores (None without reference scores)."""

    env_id: str
    dataset_id: str | None
    seeds: tuple[int, ...]
    episodes: int
    num_envs: int
    returns: np.ndarray
    reference_scores: tuple[float, float] | None
    normalized_scores: np.ndarray | None
    eor_version: str
    policy: str = ""
    seed_means: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        source = self.returns if self.normalized_scores is None else self.normalized_scores
        object.__setattr__(self, "seed_means", np.asarray(source).mean(axis=1))

    def to_dict(self) -> dict:
        return {
            "env_id": self.env_id, "dataset_id": self.dataset_id, "seeds": list(self.seeds),
            "episodes": self.episodes, "num_envs": self.num_envs,
            "returns": [[float(x) for x in row] for row in self.returns],
            "reference_scores": None if self.reference_scores is None else list(self.reference_scores),
            "normalized_scores": None if self.normalized_scores is None
            else [[float(x) for x in row] for row in self.normalized_scores],
            "eor_version": self.eor_version, "policy": self.policy,
        }

    def summary(self) -> str:
        what = "normalized score" if self.normalized_scores is not None else "return"
        per_seed = ", ".join(f"{s}: {m:.2f}" for s, m in zip(self.seeds, self.seed_means, strict=True))
        sd = self.seed_means.std(ddof=1) if len(self.seeds) > 1 else 0.0
        return (f"{self.env_id}{'' if self.dataset_id is None else ' (' + self.dataset_id + ')'}: "
                f"{what} {self.seed_means.mean():.2f} +/- {sd:.2f} over {len(self.seeds)} seed(s) x "
                f"{self.episodes} episodes  [per seed: {per_seed}]")


def _seeds(seeds) -> tuple[int, ...]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        seeds = (seeds,)
    elif isinstance(seeds, (list, tuple, range, np.ndarray)):
        seeds = tuple(seeds)
    else:  # None, True, a string, a set (unordered): a raw "not iterable" or a silent reading otherwise
        raise ValueError(f"seeds must be an integer or a list of integers, got {type(seeds).__name__} {seeds!r}")
    if not seeds:
        raise ValueError("seeds must not be empty")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s <= MAX_SEED:
            raise ValueError(f"seeds must be integers in [0, {MAX_SEED}], got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {list(seeds)}")
    return tuple(int(s) for s in seeds)


# Envs without a native vector form (the MuJoCo v5 tasks) become a sync vector env of separate instances: a
# default num_envs = episodes of 100,000 would build that many simulators at once.
MAX_SYNC_ENVS = 1000


def make_vector_env(env_id: str, num_envs: int):
    """The vector form of an evaluation env: its native vector env if it has one, else 'sync'."""
    import gymnasium as gym

    from . import registration
    registration.register_all()
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as err:
        raise ValueError(f"unknown env id {env_id!r}: {err}") from err
    mode = "vector_entry_point" if spec.vector_entry_point is not None else "sync"
    if mode == "sync" and num_envs > MAX_SYNC_ENVS:  # refused before building them, not an out-of-memory later
        raise ValueError(f"num_envs={num_envs} would build {num_envs} separate {env_id} envs in one process (a sync "
                         f"vector env, ~1.6 MB each for Hopper); give num_envs <= {MAX_SYNC_ENVS} (`--num-envs`): "
                         "episodes then run in waves")
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode)
    if not isinstance(env.single_action_space, gym.spaces.Box):
        env.close()
        raise ValueError(f"{env_id} has {env.single_action_space}; eor evaluates continuous (Box) actions only")
    return env


def run_episodes(policy: Policy, env, first_seed: int, episodes: int, progress=None,
                 max_steps: int = 100_000) -> np.ndarray:
    """Undiscounted returns of `episodes` episodes, in waves of env.num_envs, each wave seeded."""
    n = env.num_envs
    act_dim = int(np.prod(env.single_action_space.shape))
    out = np.empty(episodes)
    for start in range(0, episodes, n):
        obs, _ = env.reset(seed=first_seed + start)
        ret, alive = np.zeros(n), np.ones(n, dtype=bool)
        alive[episodes - start:] = False  # a last, partial wave: surplus envs are ignored
        for _ in range(max_steps):
            a = checked_actions(policy, np.asarray(obs), act_dim).reshape((n, *env.single_action_space.shape))
            with np.errstate(over="ignore"):
                cast = a.astype(env.single_action_space.dtype)
            if not np.isfinite(cast).all():  # finite in float64, beyond float32's range: the policy's fault
                raise ValueError(f"policy returned actions beyond the {cast.dtype} range of the action space "
                                 f"(largest |action| {np.abs(a).max():g})")
            obs, rew, term, trunc, _ = env.step(cast)
            ret += np.where(alive, rew, 0.0)
            done = alive & (np.asarray(term) | np.asarray(trunc))
            alive &= ~done
            if progress is not None and done.any():
                progress.update(int(done.sum()))
            if not alive.any():
                break
        else:
            raise RuntimeError(f"episodes did not end within {max_steps} steps")
        m = min(n, episodes - start)
        out[start:start + m] = ret[:m]
    return out


def evaluate(policy, env_id: str | None = None, dataset_id: str | None = None, episodes: int = 10,
             seeds: int | Sequence[int] = (0,), num_envs: int | None = None,
             progress: bool = False) -> EvaluationResult:
    """Evaluate `policy` for `episodes` episodes per seed on the real env; see the module docstring.

    `policy` is one policy (any form :func:`as_policy` accepts) evaluated on every seed, or a list of
    policies, one per seed (e.g. one trained agent per training seed). `env_id` may be omitted when
    `dataset_id` is given. Returns raw returns and normalized scores per seed and episode.
    """
    import eor_envs

    env_id = check_env_and_dataset(env_id, dataset_id)
    seeds = _seeds(seeds)
    if (isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer))
            or not 1 <= episodes <= MAX_EPISODES):
        raise ValueError(f"episodes must be an integer in [1, {MAX_EPISODES}], got {episodes!r}")
    num_envs = episodes if num_envs is None else num_envs
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= episodes:
        raise ValueError(f"num_envs must be an integer in [1, episodes={episodes}], got {num_envs!r}")
    num_envs = int(num_envs)
    many = isinstance(policy, (list, tuple))
    if many and len(policy) != len(seeds):
        raise ValueError(f"got {len(policy)} policies for {len(seeds)} seeds; "
                         "give one policy or one per seed")
    policies = [as_policy(p) for p in policy] if many else [as_policy(policy)] * len(seeds)
    for p in {id(p): p for p in policies}.values():
        warn_if_other_env(p, env_id)
    ref = reference_scores(env_id, dataset_id)

    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=episodes * len(seeds), desc=f"evaluate {env_id}", unit="ep", file=sys.stderr)
    env = make_vector_env(env_id, num_envs)
    try:
        returns = np.stack([run_episodes(p, env, s * EPISODE_SEED_STRIDE, episodes, bar)
                            for p, s in zip(policies, seeds, strict=True)])
    finally:
        env.close()
        if bar is not None:
            bar.close()
    if not np.isfinite(returns).all():
        raise ValueError(f"the env returned non-finite returns: {returns}")
    return EvaluationResult(
        env_id=env_id, dataset_id=dataset_id, seeds=seeds, episodes=int(episodes), num_envs=num_envs,
        returns=returns, reference_scores=ref,
        normalized_scores=None if ref is None else normalize(returns, ref),
        eor_version=eor_envs.__version__, policy=_describe(policy))


def _describe(policy) -> str:
    if isinstance(policy, (list, tuple)):
        return ", ".join(_describe(p) for p in policy)
    if isinstance(policy, (str, os.PathLike)):
        return os.fspath(policy)
    return getattr(policy, "__qualname__", type(policy).__qualname__)


# ----------------------------------------------------------------------------- CLI
def add_parser(subparsers, command: str) -> None:
    p = subparsers.add_parser(command, help="score a policy on an eor evaluation env",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", action="append", required=True,
                   help="'module:attr' (a callable, .act or SB3 .predict object) or an eor checkpoint file; "
                        "repeat once per seed to evaluate one trained agent per seed")
    p.add_argument("--env", dest="env_id", default=None, help="evaluation env id (default: the dataset's)")
    p.add_argument("--dataset", dest="dataset_id", default=None, help="dataset id (reference scores; row)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per seed (default 10)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="evaluation seeds (default 0)")
    p.add_argument("--num-envs", type=int, default=None,
                   help="parallel envs (default: episodes; at most 1,000 for envs without a native vector form, "
                        "e.g. MuJoCo)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the result as JSON ('-' for stdout)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # so that --policy mymodule:attr finds the user's own files
    policy = args.policy[0] if len(args.policy) == 1 else args.policy
    # errors (bad input, a policy that raises) go to eor_envs.cli.main: one line, or EOR_TRACEBACK=1's traceback
    if args.json != "-":
        check_output_path(args.json, "--json")  # refused before the evaluation, not after it
    result = evaluate(policy, args.env_id, args.dataset_id, args.episodes, args.seeds,
                      args.num_envs, progress=not args.no_progress)
    from .leaderboard.schema import MAX_SEEDS, MAX_TOTAL_EPISODES  # the schema imports this module: not above

    if len(result.seeds) > MAX_SEEDS or len(result.seeds) * result.episodes > MAX_TOTAL_EPISODES:
        print(f"note: {len(result.seeds)} seeds x {result.episodes} episodes is more than a leaderboard submission "
              f"holds ({MAX_SEEDS} seeds, {MAX_TOTAL_EPISODES:,} episodes in all): `eor submit` will refuse "
              "this result", file=sys.stderr)
    if args.json == "-":
        print(json.dumps(result.to_dict(), indent=2, allow_nan=False))
    else:
        print(result.summary())
        if args.json:
            print(f"wrote {atomic_write_json(args.json, result.to_dict(), allow_nan=False)}")
    return 0
