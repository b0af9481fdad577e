"""rgb_array rendering of the grid world: reward map, goal, agent and the reach boxes.

Pure NumPy rasterisation (no matplotlib), so rendering every step of a vector env stays cheap.
The orange box is the set reachable within k-1 steps, the red box the set reachable within k
steps; edge-of-reach states lie between them (as in the paper's figure 2).
"""

from __future__ import annotations

import numpy as np

from .core import GridWorldParams, reach_box, reward

_LOW = np.array([0.07, 0.05, 0.20])  # colour at reward 0
_HIGH = np.array([0.99, 0.91, 0.15])  # colour at reward 1


def render_rgb(params: GridWorldParams, agent_states: np.ndarray | None = None, k: int = 10,
               size: int = 320, half_extent: float | None = None) -> np.ndarray:
    """Image [size, size, 3] uint8 of the plane around the origin (y up)."""
    half = half_extent if half_extent is not None else float(max(np.abs(reach_box(k, params)).max(),
                                                                  np.abs(params.goal_array).max()) + 2)
    coords = np.linspace(-half, half, size)
    xx, yy = np.meshgrid(coords, coords[::-1])
    r = reward(np.stack([xx, yy], axis=-1), params)
    img = _LOW + (_HIGH - _LOW) * np.sqrt(r)[..., None]  # sqrt so the tail of the bump is visible

    def to_px(p):
        col = np.clip(((p[..., 0] + half) / (2 * half) * (size - 1)).round().astype(int), 0, size - 1)
        row = np.clip(((half - p[..., 1]) / (2 * half) * (size - 1)).round().astype(int), 0, size - 1)
        return row, col

    def box(t, colour):
        low, high = reach_box(t, params)
        (r0, c0), (r1, c1) = to_px(np.array([low[0], high[1]])), to_px(np.array([high[0], low[1]]))
        img[r0:r1 + 1, [c0, c1]] = colour
        img[[r0, r1], c0:c1 + 1] = colour

    box(0, np.array([0.8, 0.8, 0.8]))
    if k > 1:
        box(k - 1, np.array([1.0, 0.55, 0.0]))
    box(k, np.array([0.9, 0.1, 0.1]))

    def dot(p, colour, radius):
        row, col = to_px(np.asarray(p, dtype=np.float64))
        img[max(row - radius, 0):row + radius + 1, max(col - radius, 0):col + radius + 1] = colour

    dot(params.goal_array, np.array([1.0, 1.0, 1.0]), 4)
    if agent_states is not None:
        for s in np.atleast_2d(agent_states):
            dot(s, np.array([0.1, 0.9, 1.0]), 3)
    return (img * 255).astype(np.uint8)
