"""`eor train --plot RUN_DIR ...`: offline MuJoCo runs side by side, from what they wrote (metrics.csv).

The MuJoCo counterpart of the grid world's figure 2 (e, f). One colour per run, named once in (a); each
other panel's legend names its line styles. (a) the normalized score of the real-env evaluations over
training; (b) the critic over training: its mean Q at buffer inputs (thin line) and, where the run probed
(`agents.offline_probe`, every evaluation), its min-Q at dataset states (solid, dots) against the true
discounted value of the same policy from the same states (dashed); (c) that overestimation, probe_q -
probe_true, at the dataset states (solid) and at the states the same true rollouts reach after the run's k
steps (dotted: where its rollouts end, the stand-in for edge-of-reach states). For runs that probed their
rollout buffer, a second row: (d) the error at its edge-of-reach next states (thick: the last states of its
rollouts, never trained on) and at its other next states (thin); (e) and (f) the ratios edge-of-reach /
other of that error (where both errors are overestimates: a ratio of two negative errors would rank them
backwards) and of the ensemble variance (figure 3's quantity). A run's true value needs the true
simulator, which is why (b)-(f) are sparse.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from eor_envs.atomic import read_json

from .gridworld_plots import read_metrics, save_figure  # noqa: E402
from .offline_archive import edge_over_other, overestimate_ratio  # noqa: E402

# One hue per algorithm; further runs of the same algorithm (other seeds, settings) take the next shade.
COLORS = {"oracle": ["goldenrod", "saddlebrown", "orange"], "mopo": ["tab:red", "darkred", "salmon"],
          "mbpo": ["tab:blue", "navy", "lightskyblue"], "ravl": ["tab:green", "darkgreen", "yellowgreen"],
          "edac": ["tab:purple", "indigo", "plum"], "sac-n": ["tab:brown", "black", "tan"]}
# The line style of each quantity: (marker, linestyle, linewidth), shared by the plot and its legends.
STYLES = {"q_mean": ("", "-", 0.8), "probe_q": ("o", "-", 1.5), "probe_true": ("s", "--", 1.5),
          "err_data": ("o", "-", 1.5), "err_k": ("^", ":", 1.5),
          "err_edge": ("v", "-", 2.2), "err_other": ("o", "-.", 0.9)}


def _label(run_dir: Path) -> tuple[str, str]:
    spec = read_json(run_dir / "spec.json")
    hp = spec.get("hyperparameters", {})
    bits = [f"N={hp['num_critics']}" if hp.get("num_critics") else "",
            f"eta={hp['eta']:g}" if hp.get("eta") else "",
            f"k={hp['rollout_length']}" if hp.get("rollout_length") else "",
            f"lambda={hp['penalty_coef']:g}" if hp.get("penalty_coef") is not None else ""]
    return f"{spec['algo']} s{spec['seed']} ({', '.join(b for b in bits if b)})", spec["algo"]


def _line(ax, x, y, style: str, color) -> None:
    marker, ls, lw = STYLES[style]
    alpha = 0.6 if style == "q_mean" else 1.0  # the buffer mean is context for the probes, drawn faint
    ax.plot(x, y, marker=marker or None, linestyle=ls, lw=lw, ms=3.5, color=color, alpha=alpha)


def _style_legend(ax, entries: list[tuple[str, str]]) -> None:
    """A legend of line styles alone, in grey: the colours are the runs, named once in (a)."""
    handles = []
    for style, text in entries:
        marker, ls, lw = STYLES[style]
        handles.append(Line2D([], [], color="0.3", marker=marker or None, linestyle=ls, lw=lw, ms=4, label=text))
    ax.legend(handles=handles, fontsize=7)


def plot_runs(run_dirs: list[str | Path], out: str | Path) -> Path:
    """Write the figure for `run_dirs` (each with spec.json and metrics.csv) to `out` (PNG): three panels,
    six when a run probed its rollout buffer."""
    runs = []
    for d in map(Path, run_dirs):
        if not (d / "metrics.csv").is_file() or not (d / "spec.json").is_file():
            raise FileNotFoundError(f"{d} is not an `eor train` run directory (no metrics.csv/spec.json)")
        runs.append((*_label(d), read_metrics(d, ("epoch", "score"))))
    buffer_probed = any("q_err_edge" in m and np.isfinite(m["q_err_edge"]).any() for *_, m in runs)
    if buffer_probed:
        fig, grid = plt.subplots(2, 3, figsize=(17, 9))
        axes = list(grid.ravel())
    else:
        fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    ax_s, ax_q, ax_e = axes[:3]
    seen: dict[str, int] = {}
    for i, (label, algo, m) in enumerate(runs):
        shades = COLORS.get(algo, [f"C{i}"])
        color = shades[seen.get(algo, 0) % len(shades)]
        seen[algo] = seen.get(algo, 0) + 1
        ep = m["epoch"]
        ok = np.isfinite(m.get("score", np.full(len(ep), np.nan)))
        ax_s.plot(ep[ok], m["score"][ok], "o-", color=color, label=label, ms=3)
        if "q_mean" in m:
            _line(ax_q, ep, m["q_mean"], "q_mean", color)
        if "probe_q" in m:
            p = np.isfinite(m["probe_q"])
            _line(ax_q, ep[p], m["probe_q"][p], "probe_q", color)
            _line(ax_q, ep[p], m["probe_true"][p], "probe_true", color)
            _line(ax_e, ep[p], m["probe_q"][p] - m["probe_true"][p], "err_data", color)
        if "probe_q_k" in m:
            p = np.isfinite(m["probe_q_k"])
            _line(ax_e, ep[p], m["probe_q_k"][p] - m["probe_true_k"][p], "err_k", color)
        if buffer_probed and "q_err_edge" in m:
            p = np.isfinite(m["q_err_edge"])
            _line(axes[3], ep[p], m["q_err_edge"][p], "err_edge", color)
            _line(axes[3], ep[p], m["q_err_other"][p], "err_other", color)
            ratio = overestimate_ratio(m["q_err_edge"], m["q_err_other"])
            axes[4].plot(ep[np.isfinite(ratio)], ratio[np.isfinite(ratio)], "v-", color=color, ms=4)
            axes[5].plot(ep[p], m["var_edge"][p] / m["var_other"][p], "o--", color=color, ms=3.5)
    ax_s.set_title("(a) normalized score (real env)")
    ax_s.legend(fontsize=7)
    ax_q.set_title("(b) Q: buffer mean; critic vs true value at dataset states")
    _style_legend(ax_q, [("q_mean", "mean Q at buffer inputs"), ("probe_q", "critic at dataset states"),
                         ("probe_true", "true value there")])
    ax_e.set_title("(c) overestimation (critic - true value)")
    _style_legend(ax_e, [("err_data", "at dataset states"), ("err_k", "k steps on (where rollouts end)")])
    err_axes = [ax_q, ax_e]
    if buffer_probed:
        axes[3].set_title("(d) overestimation at the rollout buffer's next states")
        _style_legend(axes[3], [("err_edge", "edge-of-reach (never trained on)"), ("err_other", "other")])
        axes[4].set_title("(e) error ratio, edge-of-reach / other (where both > 0)")
        axes[5].set_title("(f) ensemble variance ratio, edge-of-reach / other")
        for ax in axes[4:]:
            ax.axhline(1.0, color="k", lw=0.6)
        err_axes.append(axes[3])
    for ax in err_axes:  # a diverging critic spans 10 to 1e5+: linear below 100, logarithmic above
        ax.set_yscale("symlog", linthresh=100.0)
    for ax in err_axes[1:]:
        ax.axhline(0.0, color="k", lw=0.6)
    for ax in axes:
        ax.set_xlabel("epoch")
    fig.tight_layout()
    return save_figure(fig, out)


def probe_table(run_dir: str | Path) -> str:
    """A markdown table of one run's evaluated epochs: score, mean Q at buffer inputs, and the probe's
    critic vs true value at dataset states and at the states k steps on, and its errors and ensemble
    variances at the buffer's edge-of-reach and other next states (where it probed)."""
    m = read_metrics(Path(run_dir))
    cols = [("epoch", "epoch", "{:.0f}"), ("score", "score", "{:.1f}"), ("q_mean", "mean Q (buffer)", "{:.1f}"),
            ("alpha", "alpha", "{:.3g}"), ("probe_q", "critic (data)", "{:.1f}"),
            ("probe_true", "true (data)", "{:.1f}"),
            ("probe_q_k", "critic (k on)", "{:.1f}"), ("probe_true_k", "true (k on)", "{:.1f}"),
            ("q_err_edge", "error (buffer edge)", "{:+.1f}"), ("q_err_other", "error (buffer other)", "{:+.1f}"),
            ("var_edge", "variance (edge)", "{:.3g}"), ("var_other", "variance (other)", "{:.3g}")]
    cols = [c for c in cols if c[0] in m]
    rows = [i for i in range(len(m["epoch"])) if np.isfinite(m.get("score", m["epoch"])[i])]
    out = ["| " + " | ".join(c[1] for c in cols) + " |", "|---" * len(cols) + "|"]
    for i in rows:
        out.append("| " + " | ".join("-" if not np.isfinite(m[k][i]) else f.format(m[k][i]) for k, _, f in cols) + " |")
    (n, err), (_, var) = edge_over_other(m, "q_err"), edge_over_other(m, "var")
    if n:
        out.append(f"\nHigher at the buffer's edge-of-reach than at its other next states: the error at {err} of {n} "
                   f"probes, the ensemble variance at {var} of {n}.")
    return "\n".join(out)
