"""What a built wheel carries: every data file the packages read at run time must match a package-data
pattern of pyproject.toml (the wheel once dropped eor_envs/learned/models/dataset_content.json, silently:
its reader treats a missing file as "no alternative builds"). And outside a checkout, the dataset
commands say what is missing instead of reading or writing site-packages."""

from __future__ import annotations

import fnmatch
from pathlib import Path

import pytest

from eor_envs.data import ids

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("eor_envs", "agents")


def _package_data() -> dict[str, list[str]]:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]


def _owning_package(path: Path) -> tuple[str, Path]:
    """The innermost package (folder with __init__.py) holding a file, and the file's path inside it."""
    folder = path.parent
    while not (folder / "__init__.py").is_file():
        folder = folder.parent
    return ".".join(folder.relative_to(ROOT).parts), path.relative_to(folder)


def test_every_non_python_file_of_the_packages_is_package_data():
    patterns = _package_data()
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*")
             if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts]
    assert any(p.name == "dataset_content.json" for p in files)  # the file that once went missing
    missed = []
    for path in files:
        package, inner = _owning_package(path)
        if not any(fnmatch.fnmatch(inner.as_posix(), pat) for pat in patterns.get(package, [])):
            missed.append(f"{package}: {inner}")
    assert not missed, f"not in [tool.setuptools.package-data]: {missed}"


def test_dataset_recipes_outside_a_checkout_give_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(ids, "shipped_dir", lambda: tmp_path / "datasets")
    with pytest.raises(FileNotFoundError, match=r"no dataset recipes at .*pip install -e"):
        ids.recipes_dir()
    from eor_envs.data.reference import policies_dir
    with pytest.raises(FileNotFoundError, match="no dataset recipes"):
        policies_dir("hopper")


def test_the_packages_under_test_are_this_checkouts():
    """A tests/ package named like a top-level one (tests/agents/__init__.py once was) makes pytest import
    the test folder under that name, and the real modules then come from wherever the editable install
    points: another checkout's code gets tested, or none (a plain install fails to import)."""
    import agents
    import eor_envs

    for module in (agents, eor_envs):
        assert Path(module.__file__).resolve().parent == ROOT / module.__name__, module.__file__
