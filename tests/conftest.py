"""Shared fixtures. As in Minari's own tests, every test gets a private dataset root."""

from __future__ import annotations

import contextlib
import warnings

import pytest


@pytest.fixture(autouse=True)
def minari_datasets_path(tmp_path_factory, monkeypatch):
    """Point MINARI_DATASETS_PATH at a fresh temp dir so no test touches the shipped datasets/."""
    root = tmp_path_factory.mktemp("minari_datasets")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture
def expect_bf16_emulation():
    """A context-manager factory: `with expect_bf16_emulation():` around building a bf16 model expects the
    RuntimeWarning of `eor_envs.hardware` on a CPU that only emulates bf16 matmuls, and nothing elsewhere."""
    from eor_envs.hardware import cpu_has_native_bf16

    @contextlib.contextmanager
    def no_emulation_warning():
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=".*emulated.*", category=RuntimeWarning)
            yield

    def ctx():
        if cpu_has_native_bf16():
            return no_emulation_warning()
        return pytest.warns(RuntimeWarning, match="emulated")
    return ctx
