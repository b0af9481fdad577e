"""agents.benchmark's pieces that do not time anything: loading CORL's edac.py without its training-only
imports (a stand-in file here: CORL is not a dependency) and the alternating-rounds timer."""

from __future__ import annotations

import sys

import pytest

from agents.benchmark import interleaved_medians, load_corl_edac

FAKE_EDAC = '''
import d4rl
import gym
import pyrallis
import torch
import wandb
from typing import Optional


def set_seed(seed: int, env: Optional[gym.Env] = None):
    pass


class Actor(torch.nn.Module):
    pass


class VectorizedCritic(torch.nn.Module):
    pass


class EDAC:
    pass


@pyrallis.wrap()
def train(config):
    wandb.init()
'''


def test_load_corl_edac_stubs_training_imports_without_leaking(tmp_path):
    path = tmp_path / "edac.py"
    path.write_text(FAKE_EDAC)
    before = {name: sys.modules.get(name) for name in ("d4rl", "gym", "pyrallis", "wandb")}
    module = load_corl_edac(path)
    assert {"Actor", "VectorizedCritic", "EDAC"} <= set(vars(module))
    assert {name: sys.modules.get(name) for name in before} == before  # the stubs were scoped to the import


def test_load_corl_edac_refuses_missing_or_wrong_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="CORL edac.py not found"):
        load_corl_edac(tmp_path / "nope.py")
    other = tmp_path / "other.py"
    other.write_text("x = 1\n")
    with pytest.raises(AttributeError, match="has no Actor"):
        load_corl_edac(other)


def test_interleaved_medians_times_every_contender_in_rounds():
    calls = []
    med = interleaved_medians({"a": (calls.append, "a"), "b": (calls.append, "b")}, rounds=3, per_round=2)
    assert set(med) == {"a", "b"} and all(v >= 0 for v in med.values())
    assert calls[:2] == ["a", "b"]  # one warm-up each
    assert calls[2:] == ["a", "a", "b", "b"] * 3  # alternating rounds, not all of a then all of b
