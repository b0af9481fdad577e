"""Shared fixtures. As in Minari's own tests, every test gets a private dataset root."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def minari_datasets_path(tmp_path_factory, monkeypatch):
    """Point MINARI_DATASETS_PATH at a fresh temp dir so no test touches the shipped datasets/."""
    root = tmp_path_factory.mktemp("minari_datasets")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root
