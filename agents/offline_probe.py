"""`eor train --probe RUN_DIR`: what a trained offline agent's critic believes against the truth.

The grid world measures the edge-of-reach effect as the Q error, estimate minus the true value of the
current policy (`agents.gridworld_diagnostics`). This is the same measurement on MuJoCo, where true
values have no closed form: from `starts` states drawn from the run's dataset, the true discounted
return of the deterministic policy is rolled out in the true simulator (`eor/<Task>Oracle-v0` with
`rollout_length = horizon`, gamma = 0.99, stopping at termination), and compared with the critics'
min_j Q_j(s, pi(s)). The critic learns the *soft* value (the entropy bonus alpha * H per step is in its
targets); with the run's final alpha that bonus is at most `alpha * H_max / (1 - gamma)`, printed beside
it. The horizon's cut costs at most gamma^horizon * r_max / (1 - gamma) (~2 for Hopper at 500 steps).

MuJoCo has no exact edge-of-reach labels. For model-based runs the probe also measures the error at the
states the same true rollouts reach after the run's rollout length k: the last step of a k-step rollout
from the data, which is where edge-of-reach states lie (they are reachable only there). If the critic's
error is larger there than at the dataset states, that is the edge-of-reach signature of section 4.

`probe_buffer` measures at the run's own edge-of-reach states instead: the next states in the rollout
buffer that are never the state of any buffer transition (the last, non-terminal, states of the
rollouts: in the buffer they are only ever bootstrapped from, never trained on, which is what makes a
state edge-of-reach in the paper's section 4), against the buffer's other non-terminal next states. A
learned model's states are put into the true simulator by `TaskSpec.state_from_obs` (root x = 0, on which
no v5 reward or termination depends). Its columns are the grid world's (`q_err_edge`, `var_edge`, ...).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from eor_envs.atomic import read_json

GAMMA = 0.99


def true_values(policy, env, seed: int, horizon: int, at_step: int = 0, options: dict | None = None
                ) -> dict[str, np.ndarray]:
    """One rollout of `policy` per start of the vector env `env` (autoreset disabled, `rollout_length >=
    horizon`), from its seeded starts (or the explicit states in `options`): the start observations `obs0`
    [n, d], their true discounted returns `v0` [n] and the steps survived `steps` [n]; and, at step `at_step`
    of the same rollouts, the observations `obs_k` [n, d], the discounted returns from there `v_k` [n] (over
    the `horizon - at_step` steps left) and `alive_k` [n] (which rollouts were still running then; the
    others' `obs_k`/`v_k` mean nothing)."""
    obs, _ = env.reset(seed=seed, options=options)
    n = len(obs)
    obs0, obs_k = np.array(obs, copy=True), np.array(obs, copy=True)
    rewards = np.zeros((horizon, n))
    alive, steps = np.ones(n, dtype=bool), np.zeros(n, dtype=int)
    alive_k = np.zeros(n, dtype=bool)
    for t in range(horizon):
        if t == at_step:
            obs_k, alive_k = np.array(obs, copy=True), alive.copy()
        obs, rew, term, trunc, _ = env.step(policy(obs))
        rewards[t] = np.where(alive, np.asarray(rew, dtype=np.float64), 0.0)
        steps += alive
        alive &= ~(np.asarray(term) | np.asarray(trunc))
        if not alive.any():
            break
    discount = GAMMA ** np.arange(horizon)[:, None]  # [horizon, 1]
    return {"obs0": obs0, "v0": (discount * rewards).sum(0), "steps": steps, "obs_k": obs_k,
            "v_k": (discount[:horizon - at_step] * rewards[at_step:]).sum(0), "alive_k": alive_k}


def probe_agent(agent, dataset_id: str, starts: int = 1000, horizon: int = 500, seed: int = 0,
                rollout_length: int | None = None) -> dict:
    """The critic's min-Q vs the true discounted value of `agent`'s deterministic policy at `starts`
    states of `dataset_id`, rolled out in the true simulator; with `rollout_length` k also at the states
    the same rollouts reach after k steps, where the agent's own k-step rollouts end: those last-step
    states are the MuJoCo stand-in for edge-of-reach states, which have no exact labels there.
    Draws no random numbers from the agent or the global generators (the starts come from the env's own
    seeded sampler), so calling it inside a training run leaves the run's trajectory unchanged."""
    k = 0 if rollout_length is None else rollout_length
    if not 0 <= k < horizon:
        raise ValueError(f"rollout_length must be in [0, horizon = {horizon}), got {rollout_length}")
    policy = _policy(agent)
    env = _oracle_env(dataset_id, starts, horizon)
    try:
        v = true_values(policy, env, seed, horizon, at_step=k)
    finally:
        env.close()

    def min_q(obs):
        return _critic(agent, obs).min(axis=0)  # [n]: the min over critics, as in the target

    q = min_q(v["obs0"])
    alpha = float(agent.log_alpha.detach().exp())
    out = {"starts": starts, "horizon": horizon, "q_estimate_mean": float(np.mean(q)),
           "true_value_mean": float(v["v0"].mean()), "q_error_mean": float(np.mean(q - v["v0"])),
           "steps_survived_mean": float(v["steps"].mean()), "alpha": alpha,
           "entropy_bonus_bound": alpha * agent.config.act_dim * np.log(2.0) / (1 - GAMMA)}
    if rollout_length is not None:
        live = v["alive_k"]  # rollouts that ended before step k have no state there
        out.update(rollout_length=k, alive_at_k=float(live.mean()), q_estimate_k_mean=float("nan"),
                   true_value_k_mean=float("nan"))
        if live.any():
            out.update(q_estimate_k_mean=float(np.mean(min_q(v["obs_k"][live]))),
                       true_value_k_mean=float(v["v_k"][live].mean()))
    return out


def _policy(agent):
    return lambda o: agent.act(o, deterministic=True)


def _critic(agent, obs: np.ndarray) -> np.ndarray:
    """Every critic's Q(s, pi(s)) [N, n] for the deterministic policy's action."""
    with torch.no_grad():
        return agent.q_values(obs, agent.act(obs, deterministic=True))


def _oracle_env(dataset_id: str, num_envs: int, horizon: int, dataset_starts: bool = True):
    """The true simulator of `dataset_id`'s task; its seeded starts are the dataset's states, or (with
    `dataset_starts=False`, for callers that reset to explicit states) v5's, which reads no dataset file."""
    import gymnasium as gym

    import eor_envs  # noqa: F401  (registers the ids)

    from .offline import TASK_PREFIX

    return gym.make_vec(f"eor/{TASK_PREFIX[dataset_id.split('/')[1]]}Oracle-v0", num_envs=num_envs,
                        dataset_id=dataset_id if dataset_starts else None, rollout_length=horizon)


def _row_keys(x: np.ndarray) -> np.ndarray:
    """One opaque key per row of a float32 array [n, d] (its bytes), for exact row matching."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    return x.view(np.dtype((np.void, x.itemsize * x.shape[1]))).ravel()


def rollout_end_mask(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """[n] bool: the buffer transitions whose next state is edge-of-reach *for this buffer*: not terminal,
    and never the state of any buffer transition. A rollout's step t + 1 starts from its step t's next
    state (the same float32 row), so these are the last states of the rollouts that ran all k steps; the
    critic is only ever bootstrapped from them, never trained on them."""
    return ~np.isin(_row_keys(arrays["next_obs"]), _row_keys(arrays["obs"])) & (arrays["done"] == 0)


def probe_buffer(agent, arrays: dict[str, np.ndarray], dataset_id: str, num_states: int = 200,
                 horizon: int = 500, seed: int = 0) -> dict[str, float]:
    """At up to `num_states` of the buffer's edge-of-reach next states (`rollout_end_mask`) and as many of
    its other non-terminal next states s': the critics' error min_j Q_j(s', pi(s')) - V^pi(s') against the
    true value of the deterministic policy rolled out from s' in the true simulator (`q_err_*`, `q_true_*`)
    and the ensemble variance Var_j Q_j(s', pi(s')) (`var_*`, figure 3's quantity); `edge_share_buffer` is
    the share of buffer transitions ending at an edge-of-reach state; `q_err_*_se` are standard errors.
    The grid world's column names (`agents.gridworld_diagnostics.DIAG_COLUMNS`). States are drawn with a
    generator of `seed`'s own."""
    from eor_envs.mujoco.tasks import get_task

    edge = rollout_end_mask(arrays)
    other = ~edge & (arrays["done"] == 0)
    finite = np.isfinite(arrays["next_obs"]).all(axis=1)  # a learned model's states could be, and are then left out
    rng = np.random.default_rng(seed)
    picks = {name: rng.choice(pool, size=min(num_states, len(pool)), replace=False)
             for name, pool in (("edge", np.flatnonzero(edge & finite)), ("other", np.flatnonzero(other & finite)))}
    out = {"edge_share_buffer": float(edge.mean()), "diag_edge_states": int(len(picks["edge"]))}
    states = arrays["next_obs"][np.concatenate(list(picks.values()))].astype(np.float64)
    out.update({f"{c}_{name}{se}": float("nan") for c, se in (("q_err", ""), ("q_err", "_se"), ("q_true", ""),
                                                               ("var", "")) for name in picks})
    if len(states) == 0:
        return out
    qpos, qvel = get_task(dataset_id.split("/")[1]).state_from_obs(states)
    env = _oracle_env(dataset_id, len(states), horizon, dataset_starts=False)  # reset to `states` below
    try:
        true = true_values(_policy(agent), env, seed, horizon, options={"qpos": qpos, "qvel": qvel})["v0"]
    finally:
        env.close()
    qs = _critic(agent, states)  # [N, n]
    var = qs.var(axis=0) if qs.shape[0] > 1 else np.zeros(qs.shape[1])
    start = 0
    for name, pick in picks.items():
        part = slice(start, start + len(pick))
        start += len(pick)
        if len(pick):
            err = qs.min(axis=0)[part] - true[part]
            out.update({f"q_err_{name}": float(err.mean()), f"q_err_{name}_se": float(err.std() / np.sqrt(len(err))),
                        f"q_true_{name}": float(true[part].mean()), f"var_{name}": float(var[part].mean())})
    return out


def probe_run(run_dir: str | Path, starts: int = 1000, horizon: int = 500, seed: int = 0) -> dict:
    """`probe_agent` for the agent in a run directory's checkpoint (the run's last saved epoch), or, in an
    archived run (results/offline/, no checkpoint), in its final networks `critics.pt`: there the rollout
    buffer is gone, so the buffer's edge-of-reach columns are left out (the archive's probe.json has them)."""
    from agents.common.buffer import EpochReplayBuffer
    from agents.common.checkpoint import load_checkpoint
    from agents.sac import SAC

    run_dir = Path(run_dir)
    spec = read_json(run_dir / "spec.json")
    if not isinstance(spec, dict):
        raise ValueError(f"{run_dir / 'spec.json'} holds a {type(spec).__name__}, not a run's spec")
    if "dataset_id" not in spec:
        other = " (a grid-world run: `eor reproduce gridworld --probe` reads it)" if "k" in spec else ""
        raise ValueError(f"{run_dir} is not an `eor train` run: its spec.json names no dataset_id{other}")
    if spec.get("algo") == "bc":
        raise ValueError(f"{run_dir} is a BC run: it has no critic to probe")
    if not (run_dir / "checkpoint.pt").is_file() and (run_dir / "critics.pt").is_file():
        networks, state = load_checkpoint(run_dir / "critics.pt"), None
        agent, epoch = SAC.from_networks_file(networks), int(networks["meta"]["epoch"])
    else:
        state = load_checkpoint(run_dir / "checkpoint.pt", expect="mbpo")["mbpo"]
        agent, epoch = SAC.from_state_dict(state["agent"]), int(state["epoch"])
    k = spec.get("hyperparameters", {}).get("rollout_length")
    probe = probe_agent(agent, spec["dataset_id"], starts=starts, horizon=horizon, seed=seed, rollout_length=k)
    if k is not None and state is not None:  # a model-based run's checkpoint holds the rollout buffer
        buffer = EpochReplayBuffer.from_state_dict(state["buffer"])
        probe.update(probe_buffer(agent, buffer.arrays(), spec["dataset_id"], starts, horizon, seed))
    return {"run": run_dir.name, "epoch": epoch, **probe}


def format_probe(p: dict) -> str:
    return (f"{p['run']} (epoch {p['epoch']}, {p['starts']} dataset states, true values over {p['horizon']} "
            f"steps in the true simulator): critic min-Q {p['q_estimate_mean']:.1f}, true value "
            f"{p['true_value_mean']:.1f}, error {p['q_error_mean']:+.1f}; the policy survives "
            f"{p['steps_survived_mean']:.0f} steps on average; alpha {p['alpha']:.3g} (soft-value bonus at most "
            f"{p['entropy_bonus_bound']:.1f})"
            + ("" if "q_estimate_k_mean" not in p else
               f"; at the states {p['rollout_length']} steps on (where the run's rollouts end; "
               f"{100 * p['alive_at_k']:.0f} % of the rollouts reach them): critic min-Q {p['q_estimate_k_mean']:.1f}, "
               f"true value {p['true_value_k_mean']:.1f}, error "
               f"{p['q_estimate_k_mean'] - p['true_value_k_mean']:+.1f}")
            + ("" if "q_err_edge" not in p else
               f"; in the rollout buffer ({100 * p['edge_share_buffer']:.1f} % of its transitions end at an "
               f"edge-of-reach state, one never trained on): error {p['q_err_edge']:+.1f} (+-{p['q_err_edge_se']:.1f}) "
               f"at {p['diag_edge_states']} of those states (true value {p['q_true_edge']:.1f}) "
               + ("(the buffer holds no other next states to compare with, as at k = 1, where every next state "
                  f"is edge-of-reach); ensemble variance {p['var_edge']:.3g}" if math.isnan(p["q_err_other"]) else
                  f"vs {p['q_err_other']:+.1f} (+-{p['q_err_other_se']:.1f}) at as many of its other next states "
                  f"(true value {p['q_true_other']:.1f}); ensemble variance {p['var_edge']:.3g} vs "
                  f"{p['var_other']:.3g}")))
