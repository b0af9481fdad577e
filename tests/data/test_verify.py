"""Manifest checksums: a fresh build verifies; a corrupted, tampered or missing file is named."""

from __future__ import annotations

import numpy as np
import pytest

from eor_envs.cli import main
from eor_envs.data import dataset_path, load_transitions
from eor_envs.data.build import build_dataset
from eor_envs.data.manifest import load_manifest, record_entry, verify_dataset
from eor_envs.data.transitions import cache_path


@pytest.fixture
def recorded(grid_recipe):
    report = build_dataset(grid_recipe.dataset_id, recipe=grid_recipe)
    record_entry(grid_recipe.dataset_id, report.manifest_entry(grid_recipe))
    return grid_recipe.dataset_id


def test_fresh_build_verifies_and_matches_the_manifest(recorded, grid_recipe):
    assert verify_dataset(recorded).ok
    again = build_dataset(recorded, recipe=grid_recipe, force=True)
    assert again.matches_manifest is True


def test_corrupted_byte_is_detected_and_named(recorded, capsys):
    f = dataset_path(recorded) / "data" / "main_data.hdf5"
    raw = bytearray(f.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    f.write_bytes(bytes(raw))
    result = verify_dataset(recorded)
    assert not result.ok and "data/main_data.hdf5 checksum mismatch" in str(result)
    assert main(["datasets", "verify", recorded]) == 1
    assert "main_data.hdf5" in capsys.readouterr().out


def test_tampered_metadata_and_missing_files_are_detected(recorded):
    meta = dataset_path(recorded) / "data" / "metadata.json"
    meta.write_text(meta.read_text().replace('"ref_max_score": 22.', '"ref_max_score": 99.'))
    assert "data/metadata.json checksum mismatch" in str(verify_dataset(recorded))
    meta.unlink()
    assert "data/metadata.json is missing" in str(verify_dataset(recorded))
    (dataset_path(recorded) / "data" / "extra.bin").write_bytes(b"x")
    assert "unexpected file data/extra.bin" in str(verify_dataset(recorded))


def test_verify_without_entry_or_build_fails_clearly(grid_recipe):
    assert "no manifest entry" in str(verify_dataset(grid_recipe.dataset_id))
    record_entry(grid_recipe.dataset_id, {"sha256": {"data/metadata.json": "0" * 64}})
    assert "not built" in str(verify_dataset(grid_recipe.dataset_id))
    assert main(["datasets", "verify", grid_recipe.dataset_id]) == 1


def test_cli_verify_ok_and_list(recorded, capsys):
    assert main(["datasets", "verify"]) == 0
    assert f"{recorded}: OK" in capsys.readouterr().out
    assert main(["datasets", "list"]) == 0
    out = capsys.readouterr().out
    assert recorded in out and "eor/walker2d/medexp-v0" in out
    assert main(["datasets", "info", recorded]) == 0
    out = capsys.readouterr().out
    assert "ref_min_score" in out and "episodes: 10" in out
    assert list(load_manifest()["datasets"]) == [recorded]


def test_transition_cache_never_serves_a_changed_dataset(recorded):
    first = load_transitions(recorded)
    assert cache_path(recorded, dataset_path(recorded).parents[2]).is_file()
    np.testing.assert_array_equal(load_transitions(recorded, cache=False)["observations"], first["observations"])
    # A cache written for other file contents is ignored (and rewritten from the dataset itself).
    import eor_envs.data.transitions as tr

    tr.write_cache(recorded, dataset_path(recorded).parents[2], {"observations": np.zeros((1, 2))}, "f" * 64)
    np.testing.assert_array_equal(load_transitions(recorded)["observations"], first["observations"])
