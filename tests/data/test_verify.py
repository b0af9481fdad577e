"""Manifest checksums: a fresh build verifies; a corrupted, tampered or missing file is named; another CPU's
rounding passes as the same content (and says so), anything more does not."""

from __future__ import annotations

import numpy as np
import pytest

from eor_envs.cli import main
from eor_envs.data import dataset_path, load_transitions
from eor_envs.data.build import build_dataset
from eor_envs.data.manifest import BUILD_RECORD, load_manifest, record_entry, record_other_build, verify_dataset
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


def _list_row(capsys, dataset_id: str) -> list[str]:
    assert main(["datasets", "list"]) == 0
    return next(line for line in capsys.readouterr().out.splitlines() if line.startswith(dataset_id)).split()


def test_list_shows_the_local_builds_statistics_and_marks_a_difference(recorded, capsys):
    entry = load_manifest()["datasets"][recorded]
    assert _list_row(capsys, recorded) == [recorded, "yes", str(entry["episodes"]), str(entry["steps"]),
                                           f"{entry['normalized_mean_return']:.1f}"]
    # As on a host whose build holds other episodes than the manifest's (docs/datasets.md): the build's numbers.
    record_entry(recorded, {**entry, "episodes": entry["episodes"] + 5, "normalized_mean_return": 12.345})
    assert _list_row(capsys, recorded)[2:] == [str(entry["episodes"]), str(entry["steps"]),
                                               f"{entry['normalized_mean_return']:.1f}*"]
    (dataset_path(recorded) / BUILD_RECORD).unlink()  # a build without its record: the manifest's numbers
    assert _list_row(capsys, recorded)[2:] == [str(entry["episodes"] + 5), str(entry["steps"]), "12.3"]


def test_transition_cache_never_serves_a_changed_dataset(recorded):
    first = load_transitions(recorded)
    assert cache_path(recorded, dataset_path(recorded).parents[2]).is_file()
    np.testing.assert_array_equal(load_transitions(recorded, cache=False)["observations"], first["observations"])
    # A cache written for other file contents is ignored (and rewritten from the dataset itself).
    import eor_envs.data.transitions as tr

    tr.write_cache(recorded, dataset_path(recorded).parents[2], {"observations": np.zeros((1, 2))}, "f" * 64)
    np.testing.assert_array_equal(load_transitions(recorded)["observations"], first["observations"])
    # A damaged cache (a flipped byte fails the zip CRC; a cut one is no zip at all) is rebuilt, not an error.
    path = cache_path(recorded, dataset_path(recorded).parents[2])
    data = bytearray(path.read_bytes())
    for damaged in (data[:len(data) // 2], data[:-40] + bytes(b ^ 0xFF for b in data[-40:-20]) + data[-20:],
                    data[:200] + bytes(b ^ 0xFF for b in data[200:400]) + data[400:]):
        path.write_bytes(bytes(damaged))
        np.testing.assert_array_equal(load_transitions(recorded)["observations"], first["observations"])


def _nudge_one_reward(recorded) -> None:
    """Change one stored reward by one ulp, as another CPU's exp would."""
    import h5py

    with h5py.File(dataset_path(recorded) / "data" / "main_data.hdf5", "r+") as f:
        r = f["episode_0/rewards"]
        r[0] = np.nextafter(r[0], np.inf)


def test_another_cpus_rounding_is_accepted_as_the_same_content_and_said_so(recorded):
    (dataset_path(recorded) / BUILD_RECORD).unlink()  # as for a dataset built on another machine
    _nudge_one_reward(recorded)
    result = verify_dataset(recorded)
    assert result.ok and "not bit-identical" in str(result) and "same content" in str(result)


def test_the_build_record_catches_even_a_one_ulp_change_since_the_build(recorded):
    _nudge_one_reward(recorded)
    result = verify_dataset(recorded)
    assert not result.ok and "data/main_data.hdf5 checksum mismatch" in str(result)
    assert "since it was built" in str(result)


def test_content_beyond_rounding_or_other_episode_ends_fail_naming_what(recorded):
    import h5py

    (dataset_path(recorded) / BUILD_RECORD).unlink()
    with h5py.File(dataset_path(recorded) / "data" / "main_data.hdf5", "r+") as f:
        f["episode_0/rewards"][0] += 1e-3
    assert "episode_0" not in str(verify_dataset(recorded))  # keys are per array name, summed over episodes
    assert "rewards sums" in str(verify_dataset(recorded)) and not verify_dataset(recorded).ok
    with h5py.File(dataset_path(recorded) / "data" / "main_data.hdf5", "r+") as f:
        f["episode_0/terminations"][0] = True
    assert "non-float arrays" in str(verify_dataset(recorded))


@pytest.mark.parametrize("change", ["negate the largest episode's rewards", "reverse episode_1's observations",
                                    "swap two episodes' actions"])
def test_content_with_the_same_magnitudes_in_another_sign_or_order_fails(recorded, change):
    """sum |x| and sum x^2 alone cannot see these (review, 2026-12-22): the signed and position-weighted sums can."""
    import h5py

    (dataset_path(recorded) / BUILD_RECORD).unlink()
    with h5py.File(dataset_path(recorded) / "data" / "main_data.hdf5", "r+") as f:
        if change.startswith("negate"):  # (far from the goal rewards are ~1e-20: below any relative tolerance)
            ep = max((k for k in f if k.startswith("episode_")), key=lambda k: f[k]["rewards"][()].sum())
            f[f"{ep}/rewards"][...] = -f[f"{ep}/rewards"][()]
        elif change.startswith("reverse"):
            f["episode_1/observations"][...] = f["episode_1/observations"][()][::-1]
        else:
            a, b = f["episode_0/actions"][()], f["episode_1/actions"][()]
            f["episode_0/actions"][...], f["episode_1/actions"][...] = b, a
    result = verify_dataset(recorded)
    assert not result.ok and "content differs" in str(result), change


def test_a_fingerprint_recorded_before_the_signed_sums_is_compared_on_what_it_holds():
    from eor_envs.fingerprint import Fingerprint, compare_fingerprints

    def fp(x):
        f = Fingerprint()
        f.add_array("x", x)
        return f.result()

    x = np.random.default_rng(0).normal(size=1000)
    assert len(fp(x)["floats"]["x"]) == 4
    old = {"exact": fp(x)["exact"], "floats": {"x": fp(x)["floats"]["x"][:2]}}  # a manifest entry from before
    assert compare_fingerprints(old, fp(x), "d") == [] and compare_fingerprints(old, fp(-x), "d") == []  # (weak)
    assert compare_fingerprints(fp(x), fp(-x), "d") and compare_fingerprints(fp(x), fp(x[::-1]), "d")
    assert compare_fingerprints(fp(x), fp(x * (1 + 1e-12)), "d") == []  # another CPU's rounding
    centred = x - x.mean()  # sum x ~ 1e-14: compared against sum |x|, rounding still passes
    assert compare_fingerprints(fp(centred), fp(centred * (1 + 1e-12)), "d") == []


def test_refresh_content_records_the_current_fingerprint_for_a_bit_identical_build_only(recorded):
    from eor_envs.data.manifest import refresh_content

    entry = load_manifest()["datasets"][recorded]
    full = entry["content"]
    entry["content"] = {**full, "floats": {k: v[:2] for k, v in full["floats"].items()}}  # as recorded before
    record_entry(recorded, entry)
    assert refresh_content(recorded) == "the entry's build"
    assert load_manifest()["datasets"][recorded]["content"] == full
    _nudge_one_reward(recorded)
    with pytest.raises(ValueError, match="bit-identical to none of the manifest's builds"):
        refresh_content(recorded)


def test_an_entry_without_content_accepts_only_bit_identical_files(recorded):
    entry = load_manifest()["datasets"][recorded]
    del entry["content"]
    record_entry(recorded, entry)
    (dataset_path(recorded) / BUILD_RECORD).unlink()
    _nudge_one_reward(recorded)
    assert "data/main_data.hdf5 checksum mismatch" in str(verify_dataset(recorded))


def test_another_cpus_recorded_build_is_accepted_and_named(recorded, grid_recipe):
    entry = load_manifest()["datasets"][recorded]
    this_build = {k: entry[k] for k in ("sha256", "content", "built_on")}
    entry["sha256"] = dict(entry["sha256"], **{"data/main_data.hdf5": "0" * 64})  # "recorded on another CPU"
    del entry["content"]
    record_entry(recorded, entry)
    assert "checksum mismatch" in str(verify_dataset(recorded))
    record_other_build(recorded, this_build)
    record_other_build(recorded, this_build)  # the same build twice is recorded once
    assert len(load_manifest()["datasets"][recorded]["other_builds"]) == 1
    result = verify_dataset(recorded)
    assert result.ok and "bit-identical to the manifest's other build 1" in str(result)


def test_add_build_keeps_the_entry_and_records_a_differing_build_once(recorded, grid_recipe, monkeypatch, capsys):
    import eor_envs.data.build as build

    entry = load_manifest()["datasets"][recorded]
    entry["sha256"] = dict(entry["sha256"], **{"data/main_data.hdf5": "0" * 64})
    del entry["content"]
    record_entry(recorded, entry)
    monkeypatch.setattr(build, "get_recipe", lambda dataset_id: grid_recipe)
    assert main(["datasets", "build", recorded, "--force", "--add-build"]) == 0
    assert "recorded as another build" in capsys.readouterr().out
    assert main(["datasets", "build", recorded, "--force", "--add-build"]) == 0
    assert "already in the manifest" in capsys.readouterr().out
    doc = load_manifest()["datasets"][recorded]
    assert doc["sha256"]["data/main_data.hdf5"] == "0" * 64 and len(doc["other_builds"]) == 1


def test_an_unreadable_build_record_is_named(recorded):
    (dataset_path(recorded) / BUILD_RECORD).write_text("{not json")
    result = verify_dataset(recorded)
    assert not result.ok and "eor_build.json is unreadable" in str(result)


@pytest.mark.parametrize("text, words", [
    ('{"datasets": {"eor/gridworld/random-v0": ', "is not valid JSON"),
    ("[]", "no 'datasets' object"),
    ('{"datasets": {"eor/hopper/medium-v0": 5}}', "entries without a 'sha256' object: eor/hopper/medium-v0"),
])
def test_a_damaged_manifest_is_named_by_every_command(private_manifest, text, words, capsys):
    private_manifest.write_text(text)
    for command in (["datasets", "list"], ["datasets", "verify"]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert str(private_manifest) in err and words in err, err


@pytest.mark.parametrize("name, cut", [("metadata.json", 30), ("main_data.hdf5", 2000)])
def test_a_truncated_dataset_file_is_named_with_the_commands_that_help(recorded, name, cut, capsys):
    f = dataset_path(recorded) / "data" / name
    f.write_bytes(f.read_bytes()[:cut])
    assert main(["datasets", "info", recorded]) == 2
    err = capsys.readouterr().err
    assert f"dataset {recorded} at" in err and "cannot be read" in err and "eor datasets build --force" in err, err
