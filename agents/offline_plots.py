"""`eor train --plot RUN_DIR ...`: offline MuJoCo runs side by side, from what they wrote (metrics.csv).

The MuJoCo counterpart of the grid world's figure 2 (e, f): (a) the normalized score of the real-env
evaluations over training; (b) the critic over training: its mean Q at buffer inputs (thin line) and, where
the run probed (`agents.offline_probe`, every evaluation), its min-Q at dataset states (solid, dots) against
the true discounted value of the same policy from the same states (dashed); (c) that overestimation,
probe_q - probe_true, at the dataset states (solid) and at the states the same true rollouts reach after
the run's k steps (dotted: where its rollouts end, the stand-in for edge-of-reach states), and, for runs
that probed their rollout buffer, at its edge-of-reach next states (thick: the last states of its
rollouts, never trained on) against its other next states (thin dash-dot); (d), for those runs, the ratios
edge-of-reach / other of that error and of the ensemble variance (figure 3's quantity). A run's true value
needs the true simulator, which is why (b)-(d) are sparse.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from eor_envs.atomic import read_json

from .gridworld_plots import read_metrics, save_figure  # noqa: E402
from .offline_archive import edge_over_other  # noqa: E402

# One hue per algorithm; further runs of the same algorithm (other seeds, settings) take the next shade.
COLORS = {"oracle": ["goldenrod", "saddlebrown", "orange"], "mopo": ["tab:red", "darkred", "salmon"],
          "mbpo": ["tab:blue", "navy", "lightskyblue"], "ravl": ["tab:green", "darkgreen", "yellowgreen"],
          "edac": ["tab:purple", "indigo", "plum"], "sac-n": ["tab:brown", "black", "tan"]}


def _label(run_dir: Path) -> tuple[str, str]:
    spec = read_json(run_dir / "spec.json")
    hp = spec.get("hyperparameters", {})
    bits = [f"N={hp['num_critics']}" if hp.get("num_critics") else "",
            f"eta={hp['eta']:g}" if hp.get("eta") else "",
            f"k={hp['rollout_length']}" if hp.get("rollout_length") else "",
            f"lambda={hp['penalty_coef']:g}" if hp.get("penalty_coef") is not None else ""]
    return f"{spec['algo']} s{spec['seed']} ({', '.join(b for b in bits if b)})", spec["algo"]


def plot_runs(run_dirs: list[str | Path], out: str | Path) -> Path:
    """Write the three-panel figure for `run_dirs` (each with spec.json and metrics.csv) to `out` (PNG)."""
    runs = []
    for d in map(Path, run_dirs):
        if not (d / "metrics.csv").is_file() or not (d / "spec.json").is_file():
            raise FileNotFoundError(f"{d} is not an `eor train` run directory (no metrics.csv/spec.json)")
        runs.append((*_label(d), read_metrics(d, ("epoch", "score"))))
    buffer_probed = any("q_err_edge" in m and np.isfinite(m["q_err_edge"]).any() for *_, m in runs)
    fig, axes = plt.subplots(1, 4 if buffer_probed else 3, figsize=(21 if buffer_probed else 16, 4.5))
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
            ax_q.plot(ep, m["q_mean"], color=color, lw=0.8, alpha=0.6)
        if "probe_q" in m:
            p = np.isfinite(m["probe_q"])
            ax_q.plot(ep[p], m["probe_q"][p], "o-", color=color, ms=3, label=f"{label}: critic")
            ax_q.plot(ep[p], m["probe_true"][p], "s--", color=color, ms=3, label=f"{label}: true")
            ax_e.plot(ep[p], m["probe_q"][p] - m["probe_true"][p], "o-", color=color, ms=3,
                      label=f"{label}: dataset states")
        if "probe_q_k" in m:
            p = np.isfinite(m["probe_q_k"])
            ax_e.plot(ep[p], m["probe_q_k"][p] - m["probe_true_k"][p], "^:", color=color, ms=4,
                      label=f"{label}: rollout-end states")
        if "q_err_edge" in m:
            p = np.isfinite(m["q_err_edge"])
            ax_e.plot(ep[p], m["q_err_edge"][p], "v-", color=color, ms=4, lw=2.2,
                      label=f"{label}: buffer edge-of-reach")
            ax_e.plot(ep[p], m["q_err_other"][p], "-.", color=color, lw=0.9, label=f"{label}: buffer other")
            axes[3].plot(ep[p], m["q_err_edge"][p] / m["q_err_other"][p], "v-", color=color, ms=4,
                         label=f"{label}: error")
            axes[3].plot(ep[p], m["var_edge"][p] / m["var_other"][p], "o--", color=color, ms=3,
                         label=f"{label}: ensemble variance")
    ax_s.set_title("(a) normalized score (real env)")
    ax_q.set_title("(b) Q: buffer mean (thin); critic vs true value at dataset states")
    ax_e.set_title("(c) overestimation (critic - true value)")
    ax_e.axhline(0.0, color="k", lw=0.6)
    if buffer_probed:
        axes[3].set_title("(d) buffer edge-of-reach / other next states")
        axes[3].axhline(1.0, color="k", lw=0.6)
    for ax in (ax_q, ax_e):  # a diverging critic spans 10 to 1e5+: linear below 100, logarithmic above
        ax.set_yscale("symlog", linthresh=100.0)
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.legend(fontsize=7)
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
