"""Building small datasets into the temp root: Minari loading, reference scores, layout, determinism, atomicity."""

from __future__ import annotations

import os

import minari
import numpy as np
import pytest

import eor_envs  # noqa: F401  (registers eor/GridWorld-v0)
from eor_envs.data import dataset_path, dataset_root, load_transitions
from eor_envs.data.build import TMP_PREFIX, build_dataset, clean_stale_builds
from eor_envs.data.reference import reference_scores
from eor_envs.gridworld import OPTIMAL_RETURN, RANDOM_RETURN, reward


def test_root_is_the_env_var(minari_datasets_path, monkeypatch, tmp_path):
    from eor_envs.data import shipped_dir

    assert dataset_root() == minari_datasets_path
    monkeypatch.setenv("MINARI_DATASETS_PATH", "")  # empty counts as unset, as eor_envs.data's default does
    assert dataset_root() == shipped_dir()
    (tmp_path / "a_file").write_text("x")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "a_file"))
    with pytest.raises(NotADirectoryError, match="MINARI_DATASETS_PATH=.*a_file is not a directory"):
        dataset_root()


def test_gridworld_build_loads_with_minari_and_has_reference_scores(grid_recipe):
    report = build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    assert report.steps == 300 and report.episodes == 10  # H = 30, whole episodes
    ds = minari.load_dataset("eor/gridworld/random-v0")
    meta = ds.storage.metadata
    assert (meta["ref_min_score"], meta["ref_max_score"]) == (RANDOM_RETURN, OPTIMAL_RETURN)
    assert (meta["ref_min_score"], meta["ref_max_score"]) == reference_scores("eor/gridworld/random-v0")
    assert meta["num_episodes_average_score"] == 1_000_000  # the exact-dynamics constants' Monte Carlo count
    assert ds.total_steps == 300 and ds.total_episodes == 10
    assert meta["algorithm_name"] == "test-policy" and "eval_env_spec" in meta
    assert "mujoco" not in " ".join(meta["requirements"]) and any(r.startswith("eor") for r in meta["requirements"])
    assert ds[0].infos == {} and "infos=dict" in repr(ds[0])  # Minari's EpisodeData.infos is a dict, never None
    returns = np.array([ep.rewards.sum() for ep in ds.iterate_episodes()])
    np.testing.assert_allclose(minari.get_normalized_score(ds, returns),
                               (returns - RANDOM_RETURN) / (OPTIMAL_RETURN - RANDOM_RETURN))
    np.testing.assert_allclose(report.mean_return, returns.mean())
    for ep in ds.iterate_episodes():  # truncated at H = 30, never terminated, starts in mu0
        assert ep.truncations[-1] and not ep.truncations[:-1].any() and not ep.terminations.any()
        assert np.all(np.abs(ep.observations[0]) <= 2.0)
        np.testing.assert_allclose(ep.rewards, reward(ep.observations[:-1]))  # reward at s


def test_transitions_are_consistent_with_the_grid_dynamics(grid_recipe):
    build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    t = load_transitions(grid_recipe.dataset_id)
    assert set(t) == {"observations", "actions", "rewards", "next_observations", "terminals", "timeouts"}
    np.testing.assert_allclose(t["next_observations"], t["observations"] + np.clip(t["actions"], -1, 1))
    assert t["timeouts"].sum() == 10 and not t["terminals"].any()


def test_mujoco_layout_carries_the_full_state(hopper_recipe):
    from eor_envs.mujoco.tasks import get_task

    report = build_dataset(hopper_recipe.dataset_id, recipe=hopper_recipe, reference=(-10.0, 1000.0))
    assert report.steps >= 400
    ds = minari.load_dataset(hopper_recipe.dataset_id)
    assert minari.get_normalized_score(ds, np.array([1000.0])) == pytest.approx(1.0)
    assert ds.storage.metadata["num_episodes_average_score"] == 100  # selection.json's reference_episodes
    assert any(r.startswith("mujoco==") for r in ds.storage.metadata["requirements"])
    task = get_task("hopper")
    for ep in ds.iterate_episodes():
        T = len(ep.actions)
        assert ep.observations.shape == (T + 1, 11) and ep.rewards.shape == (T,)
        assert ep.infos["qpos"].shape == (T + 1, 6) and ep.infos["qvel"].shape == (T + 1, 6)
        np.testing.assert_array_equal(task.observe(ep.infos["qpos"], ep.infos["qvel"]), ep.observations)
        assert ep.terminations[-1] or ep.truncations[-1]
    t = load_transitions(hopper_recipe.dataset_id)
    assert {"qpos", "qvel", "next_qpos", "next_qvel"} <= set(t)
    np.testing.assert_array_equal(task.observe(t["next_qpos"], t["next_qvel"]), t["next_observations"])


def test_build_is_deterministic(grid_recipe, tmp_path):
    a = build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    b = build_dataset(grid_recipe.dataset_id, root=tmp_path / "other", recipe=grid_recipe)
    assert a.sha256 == b.sha256 and set(a.sha256) == {"data/main_data.hdf5", "data/metadata.json"}


def test_existing_dataset_needs_force(grid_recipe):
    build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    with pytest.raises(FileExistsError, match="--force"):
        build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    build_dataset(grid_recipe.dataset_id, recipe=grid_recipe, force=True)
    assert minari.load_dataset(grid_recipe.dataset_id).total_steps == 300


def test_a_folder_without_data_is_not_a_build(grid_recipe):
    """A dataset's folder left without its data/ (by hand, or a copy cut short): every command reads it as not
    built (as `eor datasets list` does), and a build goes over it without --force."""
    from eor_envs.data.ids import is_built

    folder = dataset_path(grid_recipe.dataset_id)
    folder.mkdir(parents=True)
    (folder / "notes.txt").write_text("x")
    assert not is_built(grid_recipe.dataset_id)
    build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    assert is_built(grid_recipe.dataset_id) and not (folder / "notes.txt").exists()
    assert minari.load_dataset(grid_recipe.dataset_id).total_steps == 300


def test_interrupted_build_leaves_no_dataset(grid_recipe, monkeypatch):
    import eor_envs.data.build as build

    real = build.write_minari

    def write_then_crash(*args, **kwargs):
        real(*args, **kwargs)  # the dataset is complete in the temp root ...
        raise KeyboardInterrupt  # ... and the build is interrupted before the move

    monkeypatch.setattr(build, "write_minari", write_then_crash)
    with pytest.raises(KeyboardInterrupt):
        build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    assert not dataset_path(grid_recipe.dataset_id).exists()
    assert not list((dataset_root() / "eor").glob(TMP_PREFIX + "*"))
    assert grid_recipe.dataset_id not in minari.list_local_datasets()


def test_stale_temp_dirs_of_dead_builds_are_removed():
    stale = dataset_root() / "eor" / f"{TMP_PREFIX}999999999-eor_gridworld_random-v0"
    (stale / "eor" / "gridworld").mkdir(parents=True)
    mine = dataset_root() / "eor" / f"{TMP_PREFIX}{os.getppid()}-x"  # a live process keeps its temp dir
    mine.mkdir()
    assert clean_stale_builds(dataset_root()) == [stale]
    assert not stale.exists() and mine.exists()


def test_unknown_ids_are_rejected():
    with pytest.raises(ValueError, match="unknown eor dataset id"):
        build_dataset("eor/hopper/expert-v0")
    with pytest.raises(ValueError, match="unknown eor dataset id"):
        load_transitions("D4RL/hopper/medium-v0")


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failed_install_puts_the_old_build_back(tmp_path, monkeypatch, error):
    import os

    from eor_envs.data import build

    root, tmp_root = tmp_path / "root", tmp_path / "root" / ".tmp-x"
    final, built = root / "eor" / "grid" / "d-v0", tmp_root / "built"
    final.mkdir(parents=True)
    (final / "old.txt").write_text("old")
    built.mkdir(parents=True)
    real = os.rename

    def failing(src, dst):
        if os.fspath(src) == os.fspath(built):
            raise error  # (Ctrl-C between the two renames: the caller's finally then deletes tmp_root)
        return real(src, dst)

    monkeypatch.setattr(build.os, "rename", failing)
    with pytest.raises(type(error)):
        build._install(built, final, tmp_root, root)
    assert (final / "old.txt").read_text() == "old"
