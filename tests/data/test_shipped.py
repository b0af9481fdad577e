"""What the project ships under datasets/: every recipe resolves to shipped files, the commit budget holds,
and a fresh build reproduces the shipped manifest's dataset (the determinism `eor datasets verify` relies on)."""

from __future__ import annotations

import json

import pytest

from eor_envs.data import DATASET_IDS, MUJOCO_TASKS, shipped_dir
from eor_envs.data.build import build_dataset
from eor_envs.data.manifest import match_entry
from eor_envs.data.recipes import get_recipe, policy_path

COMMIT_BUDGET_BYTES = 60 * 1024 * 1024


def shipped_manifest() -> dict:
    return json.loads((shipped_dir() / "manifest.json").read_text())


@pytest.mark.parametrize("dataset_id", DATASET_IDS)
def test_every_recipe_resolves_to_shipped_policies(dataset_id):
    recipe = get_recipe(dataset_id)
    for source in recipe.sources:
        if source.policy not in ("random", "gridworld-noisy-optimal"):
            assert policy_path(source).is_file(), source.policy
    assert dataset_id in shipped_manifest()["datasets"]


@pytest.mark.parametrize("task", MUJOCO_TASKS)
def test_medium_is_about_a_third_of_the_expert(task):
    sel = json.loads((shipped_dir() / "policies" / task / "selection.json").read_text())
    assert sel["ref_max_score"] > sel["ref_min_score"]
    assert sel["medium"]["step"] < sel["expert"]["step"]
    # the closest checkpoint to 1/3: no other checkpoint is nearer (up to the evaluation noise)
    third = sel["ref_max_score"] / 3
    others = [c for c in sel["checkpoints"][:-1] if not c["random_actions"]]
    assert abs(sel["medium"]["return"] - third) == min(abs(c["return"] - third) for c in others)


def test_committed_data_and_policies_fit_the_budget():
    files = [p for p in shipped_dir().rglob("*") if p.is_file() and "eor" not in p.relative_to(shipped_dir()).parts]
    assert sum(p.stat().st_size for p in files) <= COMMIT_BUDGET_BYTES


def test_fresh_build_reproduces_the_shipped_dataset(tmp_path):
    """Bit for bit with one of the builds the manifest records (one per kind of CPU it was built on); on another
    kind, the same content up to float rounding (NumPy's exp, the grid world's reward, is CPU-dispatched)."""
    dataset_id = "eor/gridworld/noisy-optimal-v0"
    report = build_dataset(dataset_id, root=tmp_path)
    entry = shipped_manifest()["datasets"][dataset_id]
    problems, note = match_entry(entry, report.path, report.sha256)
    assert problems == []
    builds = [entry, *entry.get("other_builds", [])]
    assert any(b["sha256"] == report.sha256 for b in builds) or "same content" in note
    assert (report.sha256 == entry["sha256"]) == (note == "")  # a note exactly when not the entry's own bits
