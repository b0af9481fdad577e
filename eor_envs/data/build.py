"""Building a dataset from its recipe: collect, write with Minari, checksum, install atomically.

The dataset is written with `minari.create_dataset_from_buffers` into a private temp root inside the
dataset root (`<root>/eor/.build-<pid>-<name>/`, hidden from Minari and git-ignored with `datasets/eor/`),
checksummed there, and then moved into place with one `os.rename` on the same file system. An
interrupted build therefore leaves no half dataset under its id: at worst a hidden temp directory,
which the next build removes. The flat transitions are cached as well (see :mod:`.transitions`).
"""

from __future__ import annotations

import os
import shutil
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np

from ..atomic import atomic_write_json
from ..hardware import cpu_description
from .collect import Episode, collect_episodes, mujoco_state
from .ids import GRIDWORLD_ENV_ID, NAMESPACE, dataset_path, dataset_root, is_built
from .manifest import (
    BUILD_RECORD,
    checksum_dir,
    content_fingerprint,
    load_manifest,
    match_entry,
    record_entry,
    record_other_build,
)
from .policies import ActorPolicy, GridNoisyOptimalPolicy, UniformRandomPolicy
from .recipes import Recipe, Source, get_recipe, policy_path
from .reference import reference_episodes, reference_scores
from .transitions import MAIN_FILE, episodes_to_transitions, write_cache

TMP_PREFIX = ".build-"
AUTHOR, EMAIL = "eor project", "eor@users.noreply.github.com"
CODE_PERMALINK = "eor_envs/data (eor project, this checkout)"
REQUIREMENTS = ["gymnasium==1.4.0", "mujoco==4.0.1", "minari==0.5.4"]  # the MuJoCo sets' Hopper-v5 etc.
# The grid world's env is eor's own (`recover_environment` imports eor_envs.gridworld) and needs no mujoco.
GRID_REQUIREMENTS = ["gymnasium==1.4.0", "minari==0.5.4", "eor>=0.1.0"]


def dataset_requirements(env_id: str) -> list[str]:
    """Minari's `requirements` metadata: what `recover_environment` checks is installed for this env."""
    return list(GRID_REQUIREMENTS if env_id.startswith("eor/") else REQUIREMENTS)


@dataclass(frozen=True)
class BuildReport:
    dataset_id: str
    path: Path
    episodes: int
    steps: int
    mean_return: float
    normalized_mean_return: float  # D4RL convention: 100 * (R - ref_min) / (ref_max - ref_min)
    ref_min_score: float
    ref_max_score: float
    size_bytes: int
    seconds: float
    sha256: dict
    matches_manifest: bool | None  # None: the manifest has no entry for this id
    content: dict  # manifest.content_fingerprint of main_data.hdf5
    manifest_note: str = ""  # how it matches, when not bit for bit (manifest.match_entry)

    def manifest_entry(self, recipe: Recipe) -> dict:
        return {"sha256": self.sha256, "content": self.content, "built_on": cpu_description(),
                "episodes": self.episodes, "steps": self.steps,
                "mean_return": self.mean_return, "normalized_mean_return": self.normalized_mean_return,
                "ref_min_score": self.ref_min_score, "ref_max_score": self.ref_max_score,
                "size_bytes": self.size_bytes, "build_seconds": round(self.seconds, 1), "recipe": recipe.as_dict()}


def make_policy(source: Source, env: gym.Env):
    if source.policy == "random":
        return UniformRandomPolicy(env.action_space)
    if source.policy == "gridworld-noisy-optimal":
        return GridNoisyOptimalPolicy(sigma=1.0)
    return ActorPolicy(policy_path(source), stochastic=source.stochastic)


def collect_recipe(recipe: Recipe) -> list[Episode]:
    """All episodes of a recipe, source by source (source i uses the seed [recipe.seed, i])."""
    def make_env():
        return gym.make(recipe.env_id)

    probe = make_env()
    state_fn = None if recipe.env_id == GRIDWORLD_ENV_ID else mujoco_state
    episodes: list[Episode] = []
    for i, (source, size) in enumerate(zip(recipe.sources, recipe.source_sizes(), strict=True)):
        seed = int(np.random.SeedSequence([recipe.seed, i]).generate_state(1)[0])
        episodes += collect_episodes(make_env, make_policy(source, probe), size, seed, recipe.num_envs, state_fn)
    probe.close()
    return episodes


@contextmanager
def _minari_root(path: Path):
    """Point Minari at `path` for the duration (it reads MINARI_DATASETS_PATH on every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def clean_stale_builds(root: Path) -> list[Path]:
    """Remove temp dirs left by builds whose process is gone (killed mid-build)."""
    removed = []
    for tmp in (Path(root) / NAMESPACE).glob(TMP_PREFIX + "*"):
        pid = tmp.name[len(TMP_PREFIX):].split("-")[0]
        if pid.isdigit() and int(pid) != os.getpid() and _alive(int(pid)):
            continue
        shutil.rmtree(tmp, ignore_errors=True)
        removed.append(tmp)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def write_minari(recipe: Recipe, episodes: list[Episode], tmp_root: Path, reference: tuple[float, float]) -> tuple:
    """`minari.create_dataset_from_buffers` into `tmp_root` (the final move is the caller's).
    Returns the (observation, action) dtypes the episodes were stored with."""
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    env = gym.make(recipe.env_id)
    obs_dtype, act_dtype = env.observation_space.dtype, env.action_space.dtype
    buffers = [EpisodeBuffer(id=k, seed=ep.seed, **ep.arrays(obs_dtype, act_dtype)) for k, ep in enumerate(episodes)]
    ref_min, ref_max = reference
    with _minari_root(tmp_root), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari warns about every optional metadata field; ours are all set
        minari.create_dataset_from_buffers(
            recipe.dataset_id, buffers, env=env.spec, eval_env=env.spec, algorithm_name=recipe.algorithm_name,
            author=AUTHOR, author_email=EMAIL, code_permalink=CODE_PERMALINK,
            ref_min_score=ref_min, ref_max_score=ref_max,
            num_episodes_average_score=reference_episodes(recipe.dataset_id),
            description=recipe.description, requirements=dataset_requirements(recipe.env_id))
    env.close()
    return obs_dtype, act_dtype


def build_dataset(dataset_id: str, root: str | os.PathLike | None = None, force: bool = False,
                  recipe: Recipe | None = None, reference: tuple[float, float] | None = None) -> BuildReport:
    """Build `dataset_id` into `root` (default :func:`dataset_root`). Raises FileExistsError if it is
    already built and `force` is False. `recipe` and `reference` ((ref_min, ref_max)) override the
    shipped ones (tests build small sets)."""
    recipe = recipe or get_recipe(dataset_id)
    ref_min, ref_max = reference if reference is not None else reference_scores(dataset_id)
    if recipe.dataset_id != dataset_id:
        raise ValueError(f"recipe is for {recipe.dataset_id!r}, not {dataset_id!r}")
    root = Path(root) if root is not None else dataset_root()
    final = dataset_path(dataset_id, root)
    if is_built(dataset_id, root) and not force:  # a folder without data/ is no build: built over (_install)
        raise FileExistsError(f"{dataset_id} is already built at {final} (use --force to rebuild)")
    root.mkdir(parents=True, exist_ok=True)
    clean_stale_builds(root)
    t0 = time.time()
    tmp_root = root / NAMESPACE / f"{TMP_PREFIX}{os.getpid()}-{dataset_id.replace('/', '_')}"
    try:
        episodes = collect_recipe(recipe)
        dtypes = write_minari(recipe, episodes, tmp_root, (ref_min, ref_max))
        built = tmp_root / dataset_id
        sha = checksum_dir(built)
        content = content_fingerprint(built / MAIN_FILE)
        returns = np.array([sum(ep.rewards) for ep in episodes])
        # The build's own statistics beside its checksums: `eor datasets list` shows these, not the manifest's
        # (a build on another CPU can hold other episodes, see docs/datasets.md).
        stats = {"episodes": len(episodes), "steps": int(sum(len(ep) for ep in episodes)),
                 "mean_return": float(returns.mean()),
                 "normalized_mean_return": float(100 * (returns.mean() - ref_min) / (ref_max - ref_min))}
        atomic_write_json(built / BUILD_RECORD, {"sha256": sha, "built_on": cpu_description(), **stats}, indent=1)
        size = sum((built / name).stat().st_size for name in sha)
        _install(built, final, tmp_root, root)
        write_cache(dataset_id, root, episodes_to_transitions(SimpleNamespace(**ep.arrays(*dtypes))
                                                              for ep in episodes), sha[MAIN_FILE])
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    seconds = time.time() - t0
    entry = load_manifest()["datasets"].get(dataset_id)
    problems, note = match_entry(entry, final, sha) if entry is not None else ([], "")
    return BuildReport(dataset_id, final, stats["episodes"], stats["steps"], stats["mean_return"],
                       stats["normalized_mean_return"], ref_min, ref_max, size, seconds, sha,
                       None if entry is None else not problems, content, note)


def _install(built: Path, final: Path, tmp_root: Path, root: Path) -> None:
    """Move the finished dataset into place (replacing an old build) and add Minari's namespace files."""
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():
        old = tmp_root / "old"
        os.rename(final, old)
    try:
        os.rename(built, final)
    except BaseException:  # an OSError, or Ctrl-C between the renames (the caller then deletes tmp_root)
        if old is not None and not final.exists():  # put the old build back rather than leave the id with none
            os.rename(old, final)
        raise
    # Minari lists a namespace by its namespace_metadata.json; copy any the final root lacks.
    for meta in sorted(tmp_root.rglob("namespace_metadata.json")):
        target = root / meta.relative_to(tmp_root)
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(meta, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def is_new_build(report: BuildReport) -> bool:
    """Whether `report`'s files are bit for bit none of the builds its manifest entry records (a content match
    or a mismatch), i.e. what `--add-build` records."""
    return report.matches_manifest is not True or report.manifest_note.startswith(MAIN_FILE)


def build_and_record(dataset_id: str, root=None, force: bool = False, other_build: bool = False) -> BuildReport:
    """Maintainer path: build and write the result into the manifest (`other_build`: add it as another CPU's
    build of the entry, which stays as it is, unless it already matches)."""
    recipe = get_recipe(dataset_id)
    report = build_dataset(dataset_id, root, force, recipe)
    entry = report.manifest_entry(recipe)
    if not other_build:
        record_entry(dataset_id, entry)
    elif is_new_build(report):
        record_other_build(dataset_id, {k: entry[k] for k in ("sha256", "content", "built_on", "episodes", "steps",
                                                               "mean_return")})
    return report
