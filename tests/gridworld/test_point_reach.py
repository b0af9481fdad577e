"""Exact reachability from a finite start set (`ArrayStarts`): PointReach against brute-force Chebyshev distances,
ties at exactly the reach radius included (states and points on a lattice)."""

from __future__ import annotations

import numpy as np
import pytest

from eor_envs.gridworld import core
from eor_envs.gridworld.point_reach import PointReach


def _brute(states, points, k, max_step=1.0):
    d = np.abs(states[:, None, :] - points[None, :, :]).max(-1).min(1)  # Chebyshev distance to the set
    return (d > (k - 1) * max_step) & (d <= k * max_step)


@pytest.mark.parametrize("lattice", [True, False], ids=["lattice (ties at the radius)", "uniform"])
@pytest.mark.parametrize("k", [1, 2, 3, 5, 10])
def test_edge_of_reach_equals_brute_force(lattice, k):
    rng = np.random.default_rng(k)
    for _ in range(8):
        if lattice:
            points = rng.integers(-6, 7, size=(rng.integers(1, 40), 2)).astype(float)
            states = rng.integers(-20, 21, size=(2000, 2)).astype(float)
        else:
            points = rng.uniform(-5, 5, size=(rng.integers(1, 300), 2))
            states = rng.uniform(-18, 18, size=(2000, 2))
        got = PointReach(points).edge_of_reach(states, k)
        np.testing.assert_array_equal(got, _brute(states, points, k))
        assert got.any() or k == 1


def test_another_step_size_and_duplicate_points():
    rng = np.random.default_rng(0)
    points = np.repeat(rng.uniform(-3, 3, size=(50, 2)), 3, axis=0)  # each point three times
    points[:50] *= -0.0 + 1.0
    states = rng.uniform(-8, 8, size=(3000, 2))
    reach = PointReach(points, max_step=0.7)
    assert len(reach.points) == 50
    np.testing.assert_array_equal(reach.edge_of_reach(states, 4), _brute(states, points, 4, 0.7))
    np.testing.assert_array_equal(reach.reachable_at(points, 0), np.ones(len(points), dtype=bool))
    assert not reach.reachable_at(points + 1e-9, 0).any()


def test_a_dense_start_set_agrees_with_the_start_box_away_from_its_rim():
    """Starts filling [-2, 2]^2 on a fine lattice: labels equal the box's wherever the lattice's gaps cannot matter."""
    g = np.linspace(-2, 2, 81)
    points = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    states = np.random.default_rng(1).uniform(-14, 14, size=(20_000, 2))
    ex = np.abs(states).max(1) - 2  # beyond the box, in the sup norm
    far = np.abs(ex - np.round(ex)) > 0.06  # more than the lattice's spacing from a shell boundary
    np.testing.assert_array_equal(PointReach(points).edge_of_reach(states, 10)[far],
                                  core.edge_of_reach(states, 10)[far])


def test_bad_points_are_refused():
    for bad in (np.zeros((0, 2)), np.zeros((3, 3)), np.array([[0.0, np.nan]])):
        with pytest.raises(ValueError, match="start points must be a non-empty finite"):
            PointReach(bad)
    with pytest.raises(ValueError, match="rollout length k must be >= 1"):
        PointReach(np.zeros((1, 2))).edge_of_reach(np.zeros((1, 2)), 0)


@pytest.mark.parametrize("scale", [3.0, 1000.0], ids=["near the origin", "far from it"])
def test_states_k_unit_steps_from_their_start_are_decided_as_brute_force_decides(scale):
    """The states a saturating policy reaches (k or k - 1 unit steps from a non-dyadic start, summed in float64 as
    the env sums them) lie within an ulp of the reach radius: the index must decide each as the float64 distance
    test itself does, on both axes and at the strips' edges."""
    rng = np.random.default_rng(0)
    for k in (5, 10):
        points = rng.uniform(-scale, scale, size=(400, 2))
        points[:100] = np.round(points[:100] / k) * k + rng.choice([-1, 1], (100, 2)) * 1e-13  # at strip edges
        starts = points[rng.integers(0, len(points), 3000)]
        steps = rng.choice([-1.0, 0.0, 1.0], size=(3000, 2))
        steps[np.abs(steps).max(1) == 0] = 1.0
        moves = k - rng.integers(0, 2, size=3000)  # k or k - 1 steps: ties at both radii
        states = starts.copy()
        for t in range(k):
            states = states + steps * (t < moves)[:, None]  # (+ 0.0 once a state has made its moves: exact)
        got = PointReach(points).edge_of_reach(states, k)
        np.testing.assert_array_equal(got, _brute(states, points, k))
