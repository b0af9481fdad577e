"""Penalties are pure functions equal to their direct definitions; the registry adds and names them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eor_envs.learned import penalties
from eor_envs.learned.penalties import (
    available_penalties,
    disagreement_penalty,
    get_penalty,
    mopo_penalty,
    register_penalty,
)


def _members(seed=0, e=7, n=50, d=12):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(e, n, d)), np.exp(rng.normal(size=(e, n, d)))


def test_mopo_penalty_equals_direct_computation():
    means, stds = _members()
    # max over members i of sqrt(sum_j std_ij^2), all d = obs_dim + 1 dims (reward included)
    direct = np.array([max(np.sqrt(sum(stds[i, k, j] ** 2 for j in range(stds.shape[2])))
                           for i in range(stds.shape[0])) for k in range(stds.shape[1])])
    got = mopo_penalty(torch.from_numpy(means), torch.from_numpy(stds)).numpy()
    np.testing.assert_allclose(got, direct, rtol=1e-12)
    # the reward dimension counts: raising only its std raises the penalty
    stds2 = stds.copy()
    stds2[:, :, -1] += 10.0
    assert np.all(mopo_penalty(torch.from_numpy(means), torch.from_numpy(stds2)).numpy() > got)


def test_disagreement_penalty_equals_direct_computation():
    means, stds = _members(1)
    direct = np.sqrt(((means - means.mean(axis=0)) ** 2).mean(axis=0).sum(axis=-1))
    got = disagreement_penalty(torch.from_numpy(means), torch.from_numpy(stds)).numpy()
    np.testing.assert_allclose(got, direct, rtol=1e-12)
    # identical members do not disagree, whatever their std
    same = np.broadcast_to(means[:1], means.shape).copy()
    assert np.all(disagreement_penalty(torch.from_numpy(same), torch.from_numpy(stds)).numpy() == 0)


def test_penalties_are_pure():
    means, stds = (torch.from_numpy(a) for a in _members(2))
    m0, s0 = means.clone(), stds.clone()
    a, b = mopo_penalty(means, stds), mopo_penalty(means, stds)
    assert torch.equal(a, b) and torch.equal(means, m0) and torch.equal(stds, s0)


def test_register_a_penalty_and_refuse_bad_names(monkeypatch):
    monkeypatch.setattr(penalties, "_PENALTIES", dict(penalties._PENALTIES))  # keep the registry clean

    @register_penalty("mean-std")
    def mean_std(means, stds):
        return stds.mean(dim=(0, 2))

    assert "mean-std" in available_penalties() and get_penalty("mean-std") is mean_std
    with pytest.raises(ValueError, match="already registered"):
        register_penalty("mopo", mean_std)
    with pytest.raises(ValueError, match="unknown penalty 'nope'"):
        get_penalty("nope")
    with pytest.raises(ValueError, match=r"a penalty is named by a string.*got \['mopo'\]"):
        get_penalty(["mopo"])  # (unhashable: once a TypeError)
    with pytest.raises(ValueError, match="a penalty's name must be a non-empty string"):
        register_penalty(3, mean_std)
    assert {"mopo", "disagreement"} <= set(available_penalties())
