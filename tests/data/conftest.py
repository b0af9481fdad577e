"""Fixtures of the dataset tests: small recipes and a private manifest (never the shipped one)."""

from __future__ import annotations

import pytest

from eor_envs.data.recipes import Recipe, Source


@pytest.fixture(autouse=True)
def private_manifest(tmp_path, monkeypatch):
    """Point the manifest at a temp file so tests never touch datasets/manifest.json."""
    path = tmp_path / "manifest.json"
    monkeypatch.setattr("eor_envs.data.manifest.manifest_path", lambda: path)
    return path


def small_recipe(dataset_id: str, env_id: str, num_transitions: int, policy: str = "random", seed: int = 7,
                 num_envs: int = 4) -> Recipe:
    return Recipe(dataset_id, env_id, num_transitions, seed, (Source(policy, 1.0, True, "test"),), "test-policy",
                  "a small test dataset", num_envs)


@pytest.fixture
def make_recipe():
    """`make_recipe(dataset_id, env_id, num_transitions, ...)`: a one-source random-policy recipe."""
    return small_recipe


@pytest.fixture
def grid_recipe():
    return small_recipe("eor/gridworld/random-v0", "eor/GridWorld-v0", 300)


@pytest.fixture
def hopper_recipe():
    return small_recipe("eor/hopper/random-v0", "Hopper-v5", 400)
