"""The offline runs' archive (`eor train --archive RUN_DIR ...`, `eor train --summarize`): what the MuJoCo numbers
in the README and docs/offline.md rest on, kept in the repository as results/gridworld/ keeps the grid world's.

A run directory under runs/offline/ is git-ignored and its checkpoint holds the whole rollout buffer (~100 MB), so
the first MuJoCo runs' numbers outlived their directories only as quotes. Archiving a finished run writes
`<archive>/<run>/` with

- spec.json, metrics.csv: the run's settings and its per-epoch log, as trained;
- policy.pt: the final deterministic policy (`eor evaluate --policy`, `eor submit`);
- critics.pt: the final actor, critics and temperature (`SAC.networks_file`; not for BC), which
  `eor train --probe <archived run>` reads in place of the checkpoint;
- probe.json: `eor train --probe` of the final epoch, measured at archive time from the checkpoint (the only time
  the buffer's edge-of-reach states can still be measured): the critic against the true values at the data,
  k steps on, and at the buffer's edge-of-reach and other next states;
- evaluation.json: `eor evaluate` of policy.pt on the real env (100 episodes by default, the run's seed).

Every run is checked and measured before any is written, and each is written whole (`atomic_replace_dir`), so a
refused or failed archive leaves the archive as it was. `offline_table` prints the archive as one table.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from eor_envs.atomic import atomic_replace_dir, directory_lock, read_json

ARCHIVE = Path("results/offline")
COPIED = ("spec.json", "metrics.csv", "policy.pt")


def _finished_epochs(run_dir: Path, spec: dict) -> int:
    """The epochs metrics.csv logged; ValueError naming the run if it is short of its spec's epochs."""
    from .gridworld_plots import read_metrics

    done = int(read_metrics(run_dir)["epoch"].max())
    if done != int(spec["epochs"]) or not (run_dir / "policy.pt").is_file():
        raise ValueError(f"{run_dir} has trained {done} of its {spec['epochs']} epochs"
                         f"{'' if (run_dir / 'policy.pt').is_file() else ' and has no policy.pt'}: finish it "
                         "(rerun its `eor train` command) before archiving")
    return done


def _torch_bytes(obj) -> bytes:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _networks(run_dir: Path, epochs: int) -> bytes:
    """critics.pt's bytes: the run's own file, or the final networks taken from its checkpoint (runs trained
    before `eor train` wrote critics.pt)."""
    from .common.checkpoint import load_checkpoint
    from .sac import SAC

    if (run_dir / "critics.pt").is_file():
        data = (run_dir / "critics.pt").read_bytes()
        SAC.from_networks_file(load_checkpoint(run_dir / "critics.pt"))  # raises naming a damaged file
        return data
    if not (run_dir / "checkpoint.pt").is_file():
        raise ValueError(f"{run_dir} has neither critics.pt nor checkpoint.pt: its critics are gone")
    state = load_checkpoint(run_dir / "checkpoint.pt", expect="mbpo")["mbpo"]
    if int(state["epoch"]) != epochs:
        raise ValueError(f"{run_dir}/checkpoint.pt is of epoch {state['epoch']}, not the last epoch {epochs}")
    return _torch_bytes(SAC.from_state_dict(state["agent"]).networks_file(epoch=epochs, run=run_dir.name))


def _probe(run_dir: Path, epochs: int, starts: int) -> dict:
    """The final probe: probe.json's own if it was of the last epoch with as many starts (an archived run being
    re-archived has no checkpoint to measure again), else measured now."""
    from .offline_probe import probe_run

    if (run_dir / "probe.json").is_file():
        old = read_json(run_dir / "probe.json")
        if old.get("epoch") == epochs and old.get("starts") == starts:
            return old
    if not (run_dir / "checkpoint.pt").is_file():
        raise ValueError(f"{run_dir} has no checkpoint.pt to probe its last epoch with {starts} starts")
    probe = probe_run(run_dir, starts=starts)
    if probe["epoch"] != epochs:
        raise ValueError(f"{run_dir}/checkpoint.pt is of epoch {probe['epoch']}, not the last epoch {epochs}")
    return probe


def _evaluation(run_dir: Path, spec: dict, episodes: int) -> dict:
    """`eor evaluate --policy RUN/policy.pt --dataset ID --seeds SEED --episodes N` as a dict (the CLI's JSON)."""
    from eor_envs.evaluation import evaluate

    if (run_dir / "evaluation.json").is_file():
        old = read_json(run_dir / "evaluation.json")
        if old.get("episodes") == episodes and old.get("seeds") == [int(spec["seed"])]:
            return old
    return evaluate(str(run_dir / "policy.pt"), dataset_id=spec["dataset_id"], episodes=episodes,
                    seeds=(int(spec["seed"]),)).to_dict()


def archive_offline(run_dirs, archive: str | Path = ARCHIVE, probe_starts: int = 1000,
                    episodes: int = 100) -> list[Path]:
    """Archive finished `eor train` runs into `archive/<run>/` (see the module docstring); returns the archived
    directories. Unfinished, damaged or missing runs raise ValueError / FileNotFoundError naming the run before
    anything is written. A run already in the archive may be given again (its probe and evaluation are kept)."""
    prepared = []
    for run_dir in map(Path, run_dirs):
        if not (run_dir / "spec.json").is_file():
            raise FileNotFoundError(f"{run_dir} is not an `eor train` run directory (no spec.json)")
        spec = read_json(run_dir / "spec.json")
        if "algo" not in spec or "dataset_id" not in spec:
            raise ValueError(f"{run_dir}/spec.json is not an `eor train` run's (no algo or dataset_id)")
        epochs = _finished_epochs(run_dir, spec)
        files = {name: (run_dir / name).read_bytes() for name in COPIED}
        if spec["algo"] != "bc":
            files["critics.pt"] = _networks(run_dir, epochs)
            files["probe.json"] = (json.dumps(_probe(run_dir, epochs, probe_starts), indent=1) + "\n").encode()
        files["evaluation.json"] = (json.dumps(_evaluation(run_dir, spec, episodes), indent=1) + "\n").encode()
        prepared.append((run_dir.name, files))
    with directory_lock(archive):  # only once every run passed; one archiver at a time (they share .archive-tmp/)
        for name, files in prepared:
            atomic_replace_dir(Path(archive) / name, files)
    return [Path(archive) / name for name, _ in prepared]


def _q_path(q: np.ndarray, epochs: np.ndarray) -> str:
    """Mean Q at epochs 1, 20, 40, 60 (those trained) and the last, with the highest and its epoch."""
    marks = [e for e in (1, 20, 40, 60) if e < epochs.max()] + [int(epochs.max())]
    at = {int(e): v for e, v in zip(epochs, q, strict=True)}
    peak = int(np.argmax(q))
    return (", ".join(f"{at[e]:,.0f} ({e})" for e in marks if e in at)
            + f"; highest {q[peak]:,.0f} ({int(epochs[peak])})")


def archived_runs(archive: str | Path = ARCHIVE) -> list[dict]:
    """Every archived run (a directory with evaluation.json), sorted by name: `name`, `spec`, `metrics` (metrics.csv's
    numeric columns), `evaluation`, `score` (its mean normalized score, or mean return without reference scores)
    and `probe` (probe.json, None for BC)."""
    from .gridworld_plots import read_metrics

    out = []
    for d in sorted(p for p in Path(archive).iterdir() if (p / "evaluation.json").is_file()):
        ev = read_json(d / "evaluation.json")
        scores = ev["normalized_scores"] if ev.get("normalized_scores") else ev["returns"]
        out.append({"name": d.name, "spec": read_json(d / "spec.json"), "metrics": read_metrics(d),
                    "evaluation": ev, "score": float(np.mean(scores)),
                    "probe": read_json(d / "probe.json") if (d / "probe.json").is_file() else None})
    return out


def k_error(probe: dict) -> float:
    """The critic's error at the states the true rollouts reach k steps on (nan if none, or a model-free run)."""
    return probe.get("q_estimate_k_mean", math.nan) - probe.get("true_value_k_mean", math.nan)


def edge_over_other(metrics: dict, column: str) -> tuple[int, int]:
    """(probes over training, of them those where `column`_edge > `column`_other) in a run's metrics.csv columns:
    the buffer probe every `eval_every` epochs; (0, 0) for a run trained without it."""
    if f"{column}_edge" not in metrics:
        return 0, 0
    edge = np.asarray(metrics[f"{column}_edge"], dtype=float)
    other = np.asarray(metrics[f"{column}_other"], dtype=float)
    ok = np.isfinite(edge) & np.isfinite(other)
    return int(ok.sum()), int((edge[ok] > other[ok]).sum())


def overestimate_ratio(edge: np.ndarray, other: np.ndarray) -> np.ndarray:
    """edge / other where both errors are overestimates (> 0), NaN elsewhere: a ratio of two negative errors
    (often so at epoch 5) would rank them backwards, -5.7 / -2.0 = 2.9 for an edge error that is the lower."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((edge > 0) & (other > 0), edge / other, np.nan)


def offline_table(archive: str | Path = ARCHIVE) -> str:
    """One markdown row per archived run: budget, the 100-episode score, the final probe (critic and true value at
    the data, the error there and k steps on, at the buffer's edge-of-reach vs other next states) and the critic's
    mean Q over training."""
    rows = ["| run | epochs | score | critic at data | true at data | error at data | error k steps on "
            "| error at buffer edge-of-reach / other | mean Q (epoch) |", "|" + "---|" * 9]
    for run in archived_runs(archive):
        p, m = run["probe"], run["metrics"]
        score = f"{run['score']:.1f} ({run['evaluation']['episodes']} ep.)"
        if p is not None:
            k_err = k_error(p)
            probe = [f"{p['q_estimate_mean']:,.1f}", f"{p['true_value_mean']:.1f}", f"{p['q_error_mean']:+,.1f}",
                     "-" if math.isnan(k_err) else f"{k_err:+,.1f}",
                     f"{p['q_err_edge']:+,.1f} / {p['q_err_other']:+,.1f}" if "q_err_edge" in p else "-"]
            q = _q_path(m["q_mean"], m["epoch"])
        else:
            probe, q = ["-"] * 5, "-"
        rows.append(f"| {run['name']} | {run['spec']['epochs']} | {score} | " + " | ".join(probe) + f" | {q} |")
    return "\n".join(rows) + "\n"
