"""Figures and the results table of `eor reproduce gridworld`, made only from what runs wrote
(metrics.csv, history.pt): figure 2 (reward map, final policies with reach boxes, return and mean Q
over training with the bound 1/(1-gamma)), figure 3 (ensemble variance at edge-of-reach vs other
states), figure 4 (rollouts over training)."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from eor_envs.atomic import atomic_path, read_json  # noqa: E402
from eor_envs.gridworld.core import GridWorldParams, reach_box, reward  # noqa: E402

from .common.checkpoint import load_checkpoint  # noqa: E402

COLORS = {"sac": "tab:blue", "oracle": "goldenrod", "ravl": "tab:green"}


def save_figure(fig, out: str | Path, dpi: int = 110) -> Path:
    """Write `fig` as PNG to `out` atomically (temp file, then rename: a reader never sees half a figure)
    and close it."""
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(out)


def read_metrics(run_dir: Path, required: tuple[str, ...] = ("epoch",)) -> dict[str, np.ndarray]:
    """metrics.csv's numeric columns (a column with any text in it is left out); a file without rows, with a
    short row or without a `required` column raises ValueError naming the file."""
    path = Path(run_dir) / "metrics.csv"
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} holds no rows")
    if any(None in r or None in r.values() for r in rows):
        raise ValueError(f"{path} has rows whose number of fields differs from its header (a damaged file)")
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) if r[k] != "" else np.nan for r in rows])
        except ValueError:
            continue
    missing = [k for k in required if k not in out]
    if missing:
        raise ValueError(f"{path} lacks the numeric column(s) {', '.join(missing)}")
    return out


def _boxes(ax, k: int, params: GridWorldParams):
    for t, color in ((k - 1, "orange"), (k, "red")):
        lo, hi = reach_box(t, params)
        ax.add_patch(plt.Rectangle(lo, *(hi - lo), fill=False, ec=color, lw=1.2,
                                   label=f"reach box t={t}"))


def figure2(groups: dict[str, list[dict]], out: Path, k: int, params: GridWorldParams, gamma: float = 0.99):
    """groups: agent label -> list of runs (dict with metrics, history, agent key)."""
    n = len(groups)
    fig = plt.figure(figsize=(4 * (n + 1), 8))
    # 2(n+1) columns: top panels span 2, bottom panels n+1, so tight_layout sees commensurate grids.
    grid = fig.add_gridspec(2, 2 * (n + 1))
    lim = 16
    ax = fig.add_subplot(grid[0, 0:2])
    xs = np.linspace(-lim, lim, 200)
    gx, gy = np.meshgrid(xs, xs)
    ax.imshow(reward(np.stack([gx, gy], -1), params), origin="lower", extent=(-lim, lim, -lim, lim), cmap="viridis")
    _boxes(ax, k, params)
    ax.set_title(f"(a) reward, reach boxes (k={k})")
    ax.legend(fontsize=7, loc="lower left")
    for i, (label, runs) in enumerate(groups.items()):
        ax = fig.add_subplot(grid[0, 2 * (i + 1):2 * (i + 2)])
        pol = runs[0]["history"]["final_policy"]
        p, a = pol["points"], pol["actions"]
        ax.quiver(p[:, 0], p[:, 1], a[:, 0], a[:, 1], color=COLORS.get(runs[0]["agent"], "k"), angles="xy")
        _boxes(ax, k, params)
        ax.plot(*params.goal, "k*", ms=12)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_title(f"({chr(98 + i)}) {label}\nfinal policy (seed {runs[0]['seed']})", fontsize=9)
    ax_r = fig.add_subplot(grid[1, :n + 1])
    ax_q = fig.add_subplot(grid[1, n + 1:])
    for label, runs in groups.items():
        c = COLORS.get(runs[0]["agent"], None)
        for j, r in enumerate(runs):
            m = r["metrics"]
            ax_r.plot(m["epoch"], m["return_mean"], color=c, alpha=0.8, label=label if j == 0 else None)
            ax_q.plot(m["epoch"], m["q_mean"], color=c, alpha=0.8, label=label if j == 0 else None)
    from .gridworld_diagnostics import reference_returns

    optimal = reference_returns(params)[0]  # the goal's own (26.6 at (2, 4); 22.7 at the paper's (4, 8))
    ax_r.axhline(optimal, color="k", ls=":", lw=1, label=f"optimal {optimal:.1f}")
    ax_r.set_ylim(-0.5, optimal + 1.5)
    ax_r.set_title("(e) evaluation return (H=30, 100 mu0 starts)")
    ax_r.set_xlabel("epoch")
    ax_q.axhline(1.0 / (1.0 - gamma), color="k", ls="--", lw=1, label="bound 1/(1-gamma) = 100")
    ax_q.set_yscale("symlog", linthresh=100)
    ax_q.set_title("(f) mean Q at buffer inputs")
    ax_q.set_xlabel("epoch")
    ax_r.legend(fontsize=8)
    ax_q.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out)


def figure3(groups: dict[str, list[dict]], out: Path):
    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.5), squeeze=False)
    for ax, (label, runs) in zip(axes[0], groups.items(), strict=True):
        edge = np.concatenate([v for r in runs for v in r["history"]["history"]["var_edge"]] or [np.zeros(0)])
        other = np.concatenate([v for r in runs for v in r["history"]["history"]["var_other"]] or [np.zeros(0)])
        if len(edge) + len(other) == 0:
            continue
        hi = max(np.percentile(np.concatenate([edge, other]), 99) if len(edge) + len(other) else 1.0, 1e-6)
        bins = np.linspace(0, hi, 40)
        for vals, name in ((other, "not edge-of-reach"), (edge, "edge-of-reach")):
            if len(vals):
                ax.hist(np.clip(vals, 0, hi), bins=bins, alpha=0.6, density=True, label=f"{name} (n={len(vals)})")
        ax.set_title(f"{label}\nVar_j Q_j(s', pi(s')) over training (last bin: >= 99th pct)", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out)


def figure4(groups: dict[str, list[dict]], out: Path, k: int, params: GridWorldParams, columns: int = 5):
    fig, axes = plt.subplots(len(groups), columns, figsize=(3 * columns, 3 * len(groups)), squeeze=False)
    for row, (label, runs) in zip(axes, groups.items(), strict=True):
        trajs = runs[0]["history"]["history"]["trajectories"]
        epochs = sorted(trajs)
        pick = [epochs[int(round(i))] for i in np.linspace(0, len(epochs) - 1, columns)] if epochs else []
        for ax, e in zip(row, pick, strict=False):
            t = trajs[e][:32]  # [m, k+1, 2]; one plot call, NaN rows separate the rollouts
            sep = np.concatenate([t, np.full((len(t), 1, 2), np.nan)], axis=1).reshape(-1, 2)
            ax.plot(sep[:, 0], sep[:, 1], "-", lw=0.7, color=COLORS.get(runs[0]["agent"], "k"))
            ax.plot(t[:, -1, 0], t[:, -1, 1], ".", ms=3, color="k")
            _boxes(ax, k, params)
            ax.plot(*params.goal, "k*", ms=8)
            ax.set_xlim(-k - 4, k + 4)
            ax.set_ylim(-k - 4, k + 4)
            ax.set_title(f"{label}\nepoch {e}", fontsize=8)
    fig.tight_layout()
    save_figure(fig, out, dpi=100)


def load_runs(run_dirs: list[Path]) -> list[dict]:
    runs = []
    for d in run_dirs:
        spec = read_json(d / "spec.json")
        missing = [k for k in ("agent", "label", "seed") if not isinstance(spec, dict) or k not in spec]
        if missing:
            raise ValueError(f"{d / 'spec.json'} is not a grid-world run's spec (no {', '.join(missing)})")
        runs.append({"dir": d, "agent": spec["agent"], "label": spec["label"], "seed": spec["seed"], "spec": spec,
                     "metrics": read_metrics(d, ("epoch", "score", "q_mean")),
                     "history": load_checkpoint(d / "history.pt") if (d / "history.pt").is_file() else None})
    return runs
