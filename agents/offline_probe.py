"""`eor train --probe RUN_DIR`: what a trained offline agent's critic believes against the truth.

The grid world measures the edge-of-reach effect as the Q error, estimate minus the true value of the
current policy (`agents.gridworld_diagnostics`). This is the same measurement on MuJoCo, where true
values have no closed form: from `starts` states drawn from the run's dataset, the true discounted
return of the deterministic policy is rolled out in the true simulator (`eor/<Task>Oracle-v0` with
`rollout_length = horizon`, gamma = 0.99, stopping at termination), and compared with the critics'
min_j Q_j(s, pi(s)). The critic learns the *soft* value (the entropy bonus alpha * H per step is in its
targets); with the run's final alpha that bonus is at most `alpha * H_max / (1 - gamma)`, printed beside
it. The horizon's cut costs at most gamma^horizon * r_max / (1 - gamma) (~2 for Hopper at 500 steps).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

GAMMA = 0.99


def true_returns(policy, env, seed: int, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start observations [n, d], discounted returns [n], steps survived [n]) of `policy` in the vector
    env `env` (autoreset disabled, `rollout_length >= horizon`), from its seeded starts."""
    obs, _ = env.reset(seed=seed)
    start = np.array(obs, copy=True)
    ret, alive, steps = np.zeros(len(obs)), np.ones(len(obs), dtype=bool), np.zeros(len(obs), dtype=int)
    for t in range(horizon):
        obs, rew, term, trunc, _ = env.step(policy(obs))
        ret += np.where(alive, GAMMA ** t * np.asarray(rew, dtype=np.float64), 0.0)
        steps += alive
        alive &= ~(np.asarray(term) | np.asarray(trunc))
        if not alive.any():
            break
    return start, ret, steps


def probe_agent(agent, dataset_id: str, starts: int = 1000, horizon: int = 500, seed: int = 0) -> dict:
    """The critic's min-Q vs the true discounted value of `agent`'s deterministic policy at `starts`
    states of `dataset_id`, rolled out in the true simulator. Draws no random numbers from the agent or
    the global generators (the starts come from the env's own seeded sampler), so calling it inside a
    training run leaves the run's trajectory unchanged."""
    import gymnasium as gym

    import eor_envs  # noqa: F401  (registers the ids)

    from .offline import TASK_PREFIX

    task = dataset_id.split("/")[1]
    env = gym.make_vec(f"eor/{TASK_PREFIX[task]}Oracle-v0", num_envs=starts, dataset_id=dataset_id,
                       rollout_length=horizon)
    try:
        obs, ret, steps = true_returns(lambda o: agent.act(o, deterministic=True), env, seed, horizon)
    finally:
        env.close()
    act = agent.act(obs, deterministic=True)
    with torch.no_grad():
        q = agent.q_values(obs, act).min(axis=0)  # [n]: min over the critics, as in the Bellman target
    alpha = float(agent.log_alpha.detach().exp())
    return {"starts": starts, "horizon": horizon, "q_estimate_mean": float(np.mean(q)),
            "true_value_mean": float(ret.mean()), "q_error_mean": float(np.mean(q - ret)),
            "steps_survived_mean": float(steps.mean()), "alpha": alpha,
            "entropy_bonus_bound": alpha * act.shape[1] * np.log(2.0) / (1 - GAMMA)}


def probe_run(run_dir: str | Path, starts: int = 1000, horizon: int = 500, seed: int = 0) -> dict:
    """`probe_agent` for the agent in a run directory's checkpoint (the run's last saved epoch)."""
    from agents.common.checkpoint import load_checkpoint
    from agents.sac import SAC, SACConfig

    run_dir = Path(run_dir)
    spec = json.loads((run_dir / "spec.json").read_text())
    if spec.get("algo") == "bc":
        raise ValueError(f"{run_dir} is a BC run: it has no critic to probe")
    state = load_checkpoint(run_dir / "checkpoint.pt")["mbpo"]
    agent = SAC(SACConfig(**{**state["agent"]["config"], "device": "cpu"}), seed=0)
    agent.load_state_dict(state["agent"])
    probe = probe_agent(agent, spec["dataset_id"], starts=starts, horizon=horizon, seed=seed)
    return {"run": run_dir.name, "epoch": int(state["epoch"]), **probe}


def format_probe(p: dict) -> str:
    return (f"{p['run']} (epoch {p['epoch']}, {p['starts']} dataset states, true values over {p['horizon']} "
            f"steps in the true simulator): critic min-Q {p['q_estimate_mean']:.1f}, true value "
            f"{p['true_value_mean']:.1f}, error {p['q_error_mean']:+.1f}; the policy survives "
            f"{p['steps_survived_mean']:.0f} steps on average; alpha {p['alpha']:.3g} (soft-value bonus at most "
            f"{p['entropy_bonus_bound']:.1f})")
