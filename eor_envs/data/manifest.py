"""The manifest of built datasets (`datasets/manifest.json`) and checksum verification.

For each dataset id the manifest records the SHA-256 of every file of the built dataset (Minari's
`data/main_data.hdf5` and `data/metadata.json`), a content fingerprint of the episodes, its recipe and its
statistics (episodes, steps, returns, size, build time), and the CPU it was built on.

Builds are deterministic on one kind of CPU, not across kinds: NumPy's float64 exp and tanh and MKL's
matmuls pick CPU-specific kernels (AVX-512 vs AVX2) whose results differ in the last bits, so a grid-world
reward or a policy's action can differ by an ulp and `main_data.hdf5` then differs byte-wise (measured: a
build on an AVX2 host matched the manifest of an AVX-512 host for Hopper's random data, not for the grid
world's rewards or Hopper's medium policy, whose mean return agreed to 3e-10). So a build or a verify
accepts `main_data.hdf5` either bit-identical to the manifest's or, failing that, with the same content
(`eor_envs.fingerprint`: every name, shape, dtype, attribute and non-float array exactly, each float array
key's sum |x| and sum x^2 within `CONTENT_RTOL`). Every other file must match byte for byte. Rounding can
also end a chaotic episode elsewhere (HalfCheetah's policy data decorrelate entirely), so an entry may list
`other_builds`: the recipe's build on another kind of CPU, each matched the same way (`record_other_build`).
Corruption after a build is caught bit-exactly by the build's own record (`eor_build.json` beside `data/`,
the checksums of what this machine wrote), which `eor datasets verify` checks first, naming the file.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import atomic_write_json, read_json
from ..fingerprint import CONTENT_RTOL, Fingerprint, compare_fingerprints
from .ids import dataset_path, parse_dataset_id, recipes_dir

MANIFEST_NAME = "manifest.json"
MAIN_FILE = "data/main_data.hdf5"
BUILD_RECORD = "eor_build.json"  # beside data/: this machine's checksums of what it built (not a dataset file)


def manifest_path() -> Path:
    return recipes_dir() / MANIFEST_NAME


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def checksum_dir(path: Path) -> dict[str, str]:
    """{relative posix path: sha256} of every file below `path` (the dataset's files: not the build record)."""
    path = Path(path)
    return {p.relative_to(path).as_posix(): file_sha256(p) for p in sorted(path.rglob("*"))
            if p.is_file() and p.relative_to(path).as_posix() != BUILD_RECORD}


def content_fingerprint(hdf5_path: Path) -> dict:
    """`eor_envs.fingerprint` of `main_data.hdf5`: every group and dataset name and attribute exactly, each array
    under its key below the episode group (e.g. "rewards", "infos/qpos"), summed over all episodes."""
    import h5py

    fp = Fingerprint()

    def visit(name: str, obj) -> None:
        fp.add_exact(name)
        for k in sorted(obj.attrs):
            fp.add_exact(f"{k}={obj.attrs[k]!r}")
        if isinstance(obj, h5py.Dataset):
            fp.add_array(name.split("/", 1)[-1], obj[()])

    with h5py.File(hdf5_path, "r") as f:
        visit("/", f)
        f.visititems(visit)
    return fp.result()


def _match_build(build: dict, fingerprint, sha: dict[str, str]) -> tuple[list[str], str]:
    """(problems, how) against one recorded build: how is "bits" or "content" when it matches;
    `fingerprint()` gives the built file's content fingerprint (read once, when first needed)."""
    problems = compare_checksums(build["sha256"], sha)
    if not problems:
        return [], "bits"
    main_only = all(p.startswith(f"{MAIN_FILE} checksum mismatch") for p in problems)
    if main_only and "content" in build:
        content = compare_fingerprints(build["content"], fingerprint(), MAIN_FILE)
        if not content:
            return [], "content"
        problems += content
    return problems, ""


def match_entry(entry: dict, dataset_dir: Path, sha: dict[str, str] | None = None) -> tuple[list[str], str]:
    """(problems, note) of a built dataset against its manifest entry: the entry's build, or one of its
    `other_builds` (the same recipe built on other kinds of CPU, `record_other_build`), every file byte for
    byte, except that `main_data.hdf5` may instead match in content (`compare_fingerprints`). The note says
    how, when not bit for bit with the entry's own build; problems are those against the entry's own build."""
    sha = checksum_dir(dataset_dir) if sha is None else sha
    fingerprint = functools.cache(lambda: content_fingerprint(Path(dataset_dir) / MAIN_FILE))
    builds = [entry, *entry.get("other_builds", [])]
    first_problems = None
    for i, build in enumerate(builds):
        problems, how = _match_build(build, fingerprint, sha)
        if how:
            on = build.get("built_on")
            cpu = f"{on['cpu']}, {on['isa']}" if on else "an unrecorded CPU"
            whose = "the manifest's build" if i == 0 else f"the manifest's other build {i}"
            if how == "bits":
                return [], "" if i == 0 else f"bit-identical to {whose} ({cpu})"
            return [], (f"{MAIN_FILE} is not bit-identical to {whose} ({cpu}) but holds the same content "
                        f"(floats within {CONTENT_RTOL:g} relative: CPU-dependent rounding)")
        first_problems = problems if first_problems is None else first_problems
    extra = [f"nor does it match the manifest's {len(builds) - 1} other build(s)"] if len(builds) > 1 else []
    return first_problems + extra, ""


def record_other_build(dataset_id: str, build: dict) -> None:
    """Add `build` ({"sha256", "content", "built_on", "episodes", "steps", "mean_return"}) to the entry's
    `other_builds`, replacing one with the same checksums: a maintainer records what the recipe builds on
    another kind of CPU, where floats round differently and a chaotic rollout can even end an episode elsewhere."""
    doc = load_manifest()
    entry = doc["datasets"].get(dataset_id)
    if entry is None:
        raise ValueError(f"{dataset_id} has no manifest entry to add a build to (record it first)")
    others = [b for b in entry.get("other_builds", []) if b["sha256"] != build["sha256"]]
    entry["other_builds"] = [*others, build]
    record_entry(dataset_id, entry)


def refresh_content(dataset_id: str, root: Path | None = None) -> str:
    """(maintainers) Recompute the content fingerprint of the manifest's build that the local build of `dataset_id`
    equals byte for byte, in the current fingerprint's form (fingerprints recorded before 2026-12-22 lack the
    signed sums), and record it. Only a bit-identical build is refreshed, so the fingerprint is that build's.
    Returns which build was refreshed; ValueError if none matches."""
    path = dataset_path(dataset_id, root)
    entry = load_manifest()["datasets"].get(dataset_id)
    if entry is None:
        raise ValueError(f"{dataset_id} has no manifest entry")
    sha = checksum_dir(path)
    builds = [entry, *entry.get("other_builds", [])]
    i = next((i for i, b in enumerate(builds) if not compare_checksums(b["sha256"], sha)), None)
    if i is None:
        raise ValueError(f"{path} is bit-identical to none of the manifest's builds of {dataset_id}: its content "
                         "fingerprint would not be theirs")
    builds[i]["content"] = content_fingerprint(path / MAIN_FILE)
    record_entry(dataset_id, entry)
    return "the entry's build" if i == 0 else f"other build {i}"


def load_manifest() -> dict:
    path = manifest_path()
    if not path.is_file():
        return {"datasets": {}}
    doc = read_json(path)
    entries = doc.get("datasets") if isinstance(doc, dict) else None
    bad = ([k for k, v in entries.items() if not (isinstance(v, dict) and isinstance(v.get("sha256"), dict))]
           if isinstance(entries, dict) else None)
    if bad is None or bad:
        what = "no 'datasets' object" if bad is None else f"entries without a 'sha256' object: {', '.join(bad)}"
        raise ValueError(f"{path} is not a dataset manifest ({what}); restore the shipped one with "
                         "`git checkout -- datasets/manifest.json`")
    return doc


def record_entry(dataset_id: str, entry: dict) -> None:
    """Write (or replace) one dataset's entry, atomically (temp file + rename)."""
    parse_dataset_id(dataset_id)
    doc = load_manifest()
    doc["datasets"][dataset_id] = entry
    doc["datasets"] = dict(sorted(doc["datasets"].items()))
    atomic_write_json(manifest_path(), doc, indent=1)


@dataclass
class Verification:
    dataset_id: str
    ok: bool
    problems: list[str] = field(default_factory=list)
    note: str = ""

    def __str__(self) -> str:
        if self.ok:
            return f"{self.dataset_id}: OK" + (f" ({self.note})" if self.note else "")
        return f"{self.dataset_id}: FAILED: " + "; ".join(self.problems)


def compare_checksums(expected: dict[str, str], actual: dict[str, str]) -> list[str]:
    problems = [f"{name} is missing" for name in sorted(set(expected) - set(actual))]
    problems += [f"unexpected file {name}" for name in sorted(set(actual) - set(expected))]
    problems += [f"{name} checksum mismatch (sha256 {actual[name][:12]}..., expected {expected[name][:12]}...)"
                 for name in sorted(set(expected) & set(actual)) if expected[name] != actual[name]]
    return problems


def read_build_record(path: Path) -> dict | None:
    """The record a build wrote beside `data/` (checksums, CPU, statistics); None if there is none. Raises
    ValueError if it is there but unreadable."""
    record = path / BUILD_RECORD
    if not record.is_file():
        return None
    try:
        data = read_json(record)
    except ValueError as err:
        raise ValueError(f"{record} is unreadable: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{record} is unreadable: not a JSON object")
    return data


def verify_dataset(dataset_id: str, root: Path | None = None, manifest: dict | None = None) -> Verification:
    """Compare a built dataset's files with the manifest's checksums."""
    manifest = load_manifest() if manifest is None else manifest
    entry = manifest["datasets"].get(dataset_id)
    if entry is None:
        return Verification(dataset_id, False, [f"no manifest entry in {manifest_path()}"])
    path = dataset_path(dataset_id, root)
    if not path.is_dir():
        return Verification(dataset_id, False, [f"not built at {path} (run `eor datasets build {dataset_id}`)"])
    sha = checksum_dir(path)
    try:
        record = read_build_record(path)
        built = None if record is None else record["sha256"]
    except (ValueError, KeyError):
        return Verification(dataset_id, False, [f"{BUILD_RECORD} is unreadable (rebuild the dataset, or delete "
                                                "the file to check against the manifest alone)"])
    if built is not None:  # bit-exact against what this machine built: corruption since then is named
        changed = compare_checksums(built, sha)
        if changed:
            return Verification(dataset_id, False, [f"{p} (since it was built)" for p in changed])
    problems, note = match_entry(entry, path, sha)
    return Verification(dataset_id, not problems, problems, note)
