"""The manifest of built datasets (`datasets/manifest.json`) and checksum verification.

For each dataset id the manifest records the SHA-256 of every file of the built dataset (Minari's
`data/main_data.hdf5` and `data/metadata.json`), its recipe and its statistics (episodes, steps,
returns, size, build time). Builds are deterministic, so a fresh `eor datasets build` reproduces
these checksums (with the pinned package versions) and `eor datasets verify` detects a corrupted or
tampered dataset, naming the file.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import atomic_write_json
from .ids import dataset_path, parse_dataset_id, shipped_dir

MANIFEST_NAME = "manifest.json"


def manifest_path() -> Path:
    return shipped_dir() / MANIFEST_NAME


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def checksum_dir(path: Path) -> dict[str, str]:
    """{relative posix path: sha256} of every file below `path`."""
    path = Path(path)
    return {p.relative_to(path).as_posix(): file_sha256(p) for p in sorted(path.rglob("*")) if p.is_file()}


def load_manifest() -> dict:
    path = manifest_path()
    if not path.is_file():
        return {"datasets": {}}
    return json.loads(path.read_text())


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

    def __str__(self) -> str:
        return f"{self.dataset_id}: " + ("OK" if self.ok else "FAILED: " + "; ".join(self.problems))


def compare_checksums(expected: dict[str, str], actual: dict[str, str]) -> list[str]:
    problems = [f"{name} is missing" for name in sorted(set(expected) - set(actual))]
    problems += [f"unexpected file {name}" for name in sorted(set(actual) - set(expected))]
    problems += [f"{name} checksum mismatch (sha256 {actual[name][:12]}..., expected {expected[name][:12]}...)"
                 for name in sorted(set(expected) & set(actual)) if expected[name] != actual[name]]
    return problems


def verify_dataset(dataset_id: str, root: Path | None = None, manifest: dict | None = None) -> Verification:
    """Compare a built dataset's files with the manifest's checksums."""
    manifest = load_manifest() if manifest is None else manifest
    entry = manifest["datasets"].get(dataset_id)
    if entry is None:
        return Verification(dataset_id, False, [f"no manifest entry in {manifest_path()}"])
    path = dataset_path(dataset_id, root)
    if not path.is_dir():
        return Verification(dataset_id, False, [f"not built at {path} (run `eor datasets build {dataset_id}`)"])
    problems = compare_checksums(entry["sha256"], checksum_dir(path))
    return Verification(dataset_id, not problems, problems)
