"""What a trained grid-world critic believes along the way from the start to the goal, against the
truth: `eor reproduce gridworld --probe RUN_DIR [...]`.

At 5 points on the segment from the centre of mu0 (0, 0) to the goal g, and for three actions (the
deterministic policy's, one step towards g `clip(g - s, -1, 1)`, and standing still), it prints the
critics' min_j Q_j(s, a) (the value the actor maximises) and the true Q^pi(s, a) of the current
deterministic policy (Monte Carlo in the true dynamics, tail below 0.01). A critic that ranks the
goal below the start, or gives every action the same value, explains a policy that stops moving;
the coherence row |mean_j u_j| of the critics' unit action-gradients u_j = grad_a Q_j / |grad_a Q_j| at the
policy's action (1: all critics agree which way is up; 0: they cancel, EDAC's diversity floor, where the min
over critics has no consistent direction of ascent and the actor no direction to move in);
the per-epoch diagnostics (`agents.gridworld_diagnostics`) measure errors at buffer states only.
It reads the run's last checkpoint (`checkpoint.pt`, written every 5 epochs) or, where there is none (a run
archived under results/gridworld), the final networks a finished run writes (`critics.pt`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from eor_envs.atomic import read_json
from eor_envs.gridworld.core import GridWorldParams
from eor_envs.gridworld.values import policy_q_value

from .common.checkpoint import load_checkpoint
from .gridworld import GridRunSpec
from .sac import SAC, critic_action_gradients

FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _load(path: Path):
    try:
        return load_checkpoint(path)
    except Exception as e:  # torch raises many kinds of errors on a truncated or foreign file
        raise ValueError(f"cannot read {path} (truncated or not written by eor?): {e}") from e


def load_run_agent(run_dir: str | Path) -> tuple[SAC, dict, int]:
    """(agent at the last checkpoint, the run's spec.json, that checkpoint's epoch)."""
    run_dir = Path(run_dir)
    spec_path = run_dir / "spec.json"
    if not spec_path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a grid-world run directory (no spec.json)")
    spec = read_json(spec_path)
    if not isinstance(spec, dict):
        raise ValueError(f"{spec_path} holds a {type(spec).__name__}, not a run's spec")
    if "dataset_id" in spec:
        raise ValueError(f"{run_dir} is an `eor train` run of {spec['dataset_id']}, not a grid-world run: "
                         "`eor train --probe` reads it")
    if not (run_dir / "checkpoint.pt").is_file() and (run_dir / "critics.pt").is_file():
        state = _load(run_dir / "critics.pt")  # a finished (or archived) run's final networks
        try:
            agent = SAC.from_networks_file(state)
        except ValueError as e:
            raise ValueError(f"{run_dir / 'critics.pt'}: {e}") from None
        return agent, spec, int(state["meta"]["epoch"])
    if not (run_dir / "checkpoint.pt").is_file():
        raise FileNotFoundError(f"{run_dir} has no checkpoint.pt or critics.pt, which hold the critics --probe reads "
                                f"(runs archived before 2026-12-17 keep only their policy): probe the run's "
                                f"directory under runs/gridworld, or rerun it there")
    state = _load(run_dir / "checkpoint.pt")
    if not isinstance(state, dict) or "agent" not in state.get("mbpo", {}):
        raise ValueError(f"{run_dir / 'checkpoint.pt'} is not a grid-world run checkpoint (no mbpo.agent)")
    return SAC.from_state_dict(state["mbpo"]["agent"]), spec, int(state["mbpo"]["epoch"])


def probe(agent: SAC, params: GridWorldParams, fractions=FRACTIONS) -> dict[str, np.ndarray]:
    """points [P, 2], and for each action name: actions [P, 2], critic min-Q [P], true Q^pi [P]."""
    goal = np.asarray(params.goal, dtype=np.float64)
    pts = np.outer(np.asarray(fractions, dtype=np.float64), goal)

    out: dict[str, np.ndarray] = {"points": pts}
    for name, act in (("policy", agent.act(pts).astype(np.float64)), ("toward goal", np.clip(goal - pts, -1, 1)),
                      ("stay", np.zeros_like(pts))):
        out[f"{name}/action"] = act
        out[f"{name}/critic"] = agent.q_values(pts, act).min(axis=0)
        out[f"{name}/true"] = policy_q_value(agent.act, pts, act, params, tail_tol=0.01)
    out["coherence"] = gradient_coherence(agent, pts, out["policy/action"])
    return out


def gradient_coherence(agent: SAC, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    """|mean_j u_j| [P] for the critics' unit action-gradients u_j at (obs, act) (1 for a single critic)."""
    o = torch.as_tensor(obs, dtype=torch.float32, device=agent.device)
    a = torch.as_tensor(act, dtype=torch.float32, device=agent.device)
    _, grads = critic_action_gradients(agent.critic, o, a)  # [N, P, A]
    unit = grads / grads.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return unit.mean(dim=0).norm(dim=-1).detach().cpu().numpy()


def probe_report(run_dir: str | Path) -> str:
    agent, spec, epoch = load_run_agent(run_dir)
    params = GridWorldParams(goal=GridRunSpec.from_json(spec).goal)
    res = probe(agent, params)
    pts = res["points"]
    head = "| action | " + " | ".join(f"({x:g}, {y:g})" for x, y in pts) + " |"
    lines = [f"{Path(run_dir).name} ({spec.get('label', '?')}), checkpoint epoch {epoch}, alpha "
             f"{float(agent.alpha.detach()):.3g}: critic min-Q / true Q^pi from the start (0, 0) to the goal",
             "", head, "|---" * (len(pts) + 1) + "|"]
    for name in ("policy", "toward goal", "stay"):
        cells = [f"{c:.1f} / {t:.1f}" for c, t in zip(res[f"{name}/critic"], res[f"{name}/true"], strict=True)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("| coherence | " + " | ".join(f"{c:.2f}" for c in res["coherence"]) + " |")
    acts = ", ".join(f"({a:+.2f}, {b:+.2f})" for a, b in res["policy/action"])
    lines.append(f"\npolicy actions at those points: {acts}")
    return "\n".join(lines)
