"""How good is a learned model? Rollouts in the model env and the oracle env from the same states.

From `num_starts` dataset states, both envs run max(horizons) steps with actions from one of:
* "dataset": the dataset's own next actions (only from states with that many steps left in their
  episode), the same open-loop sequence in both envs;
* "random": uniform random actions, the same in both envs;
* "policy": a trained agent, closed loop: each env acts with the deterministic actor at its OWN
  states, as in the RAVL paper's table 3 (there: the agent being trained). The default actor is the
  dataset's task expert (`datasets/policies/<task>/selection.json`); any shipped-format actor file
  can be given (`policy_path`).
Reported (the `eor model eval` table):

* per horizon h: the L2 error between model and true observation after h steps, over the rollouts
  that neither env terminated before step h (mean, median, and the count);
* the per-step reward in model vs true rollouts, mean and std over every step each env ran (the
  RAVL paper's table 3 compares these).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QualityReport:
    dataset_id: str
    model_path: str
    actions: str
    num_starts: int
    horizon_error: dict[int, dict[str, float]]  # h -> {"mean", "median", "count"}
    reward_model: tuple[float, float]  # (mean, std) of per-step unpenalized model reward
    reward_true: tuple[float, float]
    start_indices: list[int]  # the dataset transitions the rollouts started from

    def format(self) -> str:
        lines = [f"model {self.model_path} on {self.dataset_id}: {self.num_starts} starts, {self.actions} actions",
                 f"{'horizon':>8} {'mean L2 err':>12} {'median':>10} {'rollouts':>9}"]
        for h, e in self.horizon_error.items():
            lines.append(f"{h:>8d} {e['mean']:>12.4f} {e['median']:>10.4f} {int(e['count']):>9d}")
        (mm, ms), (tm, ts) = self.reward_model, self.reward_true
        lines.append(f"per-step reward: model {mm:.3f} +- {ms:.3f}   true {tm:.3f} +- {ts:.3f}")
        return "\n".join(lines)


def _dataset_action_starts(tr: dict[str, np.ndarray], horizon: int) -> np.ndarray:
    """Transition indices i such that transitions i..i+horizon-1 are consecutive steps of one episode."""
    n = len(tr["observations"])
    cont = np.zeros(n, dtype=bool)  # transition j is followed by j+1 in the same episode
    cont[:-1] = np.all(tr["next_observations"][:-1] == tr["observations"][1:], axis=1)
    cont &= ~np.asarray(tr["terminals"], dtype=bool) & ~np.asarray(tr["timeouts"], dtype=bool)
    run = np.zeros(n + 1, dtype=np.int64)  # run[i] = consecutive continuations from i on
    for j in range(n - 1, -1, -1):
        run[j] = run[j + 1] + 1 if cont[j] else 0
    return np.flatnonzero(run[:n] >= horizon - 1)


def evaluate_model(model_path, dataset_id: str | None = None, num_starts: int = 1000,
                   horizons: tuple[int, ...] = (1, 5, 10), actions: str = "dataset", seed: int = 0,
                   deterministic: bool = False, policy_path=None) -> QualityReport:
    """Compare the model env with the oracle env from the same `num_starts` dataset states."""
    from ..mujoco.oracle import make_oracle_vector_env
    from .datasets import load_transitions
    from .env import make_model_vector_env

    if actions not in ("dataset", "random", "policy"):
        raise ValueError(f"actions must be 'dataset', 'random' or 'policy', got {actions!r}")
    if policy_path is not None and actions != "policy":
        raise ValueError("a policy file is only used with actions='policy'")
    if num_starts < 1 or not horizons or min(horizons) < 1:
        raise ValueError(f"need num_starts >= 1 and horizons >= 1, got {num_starts}, {horizons}")
    horizons = tuple(sorted(set(int(h) for h in horizons)))
    H = horizons[-1]
    model_env = make_model_vector_env(num_starts, dataset_id=dataset_id, model_path=model_path,
                                      rollout_length=H, deterministic=deterministic)
    dataset_id, task = model_env.dataset_id, model_env.task
    tr = load_transitions(dataset_id)
    if "qpos" not in tr or "qvel" not in tr:
        raise ValueError(f"dataset {dataset_id!r} has no qpos/qvel: the oracle cannot start from its states")
    rng = np.random.default_rng(seed)
    pool = _dataset_action_starts(tr, H) if actions == "dataset" else np.arange(len(tr["observations"]))
    if len(pool) == 0:
        raise ValueError(f"no episode of {dataset_id!r} has {H} steps left to replay its actions from")
    idx = pool[rng.integers(0, len(pool), size=num_starts)]
    qpos, qvel = tr["qpos"][idx], tr["qvel"][idx]
    policy = _load_policy(task.name, policy_path, task.obs_dim) if actions == "policy" else None
    oracle_env = make_oracle_vector_env(num_starts, task=task, rollout_length=H, num_threads=1)
    try:
        m_obs, _ = model_env.reset(seed=seed, options={"observations": task.observe(qpos, qvel)})
        o_obs, _ = oracle_env.reset(seed=seed, options={"qpos": qpos, "qvel": qvel})
        m_alive = np.ones(num_starts, dtype=bool)  # not terminated before the current step
        o_alive = np.ones(num_starts, dtype=bool)
        errors, m_rew, o_rew = {}, [], []
        for t in range(1, H + 1):
            if actions == "dataset":
                m_act = o_act = np.asarray(tr["actions"][idx + t - 1], dtype=np.float32)
            elif actions == "random":
                m_act = o_act = rng.uniform(-1, 1, size=(num_starts, task.act_dim)).astype(np.float32)
            else:  # closed loop: each env's own states
                m_act, o_act = policy.sample(m_obs, []), policy.sample(o_obs, [])
            both = m_alive & o_alive
            m_obs, m_r, m_term, _, _ = model_env.step(m_act)  # no penalty: m_r is the model's reward
            o_obs, o_r, o_term, _, _ = oracle_env.step(o_act)
            m_rew.append(m_r[m_alive])
            o_rew.append(o_r[o_alive])
            if t in horizons:
                err = np.linalg.norm(m_obs[both] - o_obs[both], axis=1)
                errors[t] = {"mean": float(err.mean()) if len(err) else float("nan"),
                             "median": float(np.median(err)) if len(err) else float("nan"),
                             "count": float(len(err))}
            m_alive &= ~m_term
            o_alive &= ~o_term
    finally:
        oracle_env.close()
    m_rew, o_rew = np.concatenate(m_rew), np.concatenate(o_rew)
    label = actions if policy is None else f"policy {policy.path}"
    return QualityReport(dataset_id=dataset_id, model_path=str(model_env.model_path), actions=label,
                         num_starts=num_starts, horizon_error=errors,
                         reward_model=(float(m_rew.mean()), float(m_rew.std())),
                         reward_true=(float(o_rew.mean()), float(o_rew.std())), start_indices=idx.tolist())


def _load_policy(task_name: str, policy_path, obs_dim: int):
    """The deterministic actor of `policy_path`, or of the task's shipped expert."""
    from ..data.policies import ActorPolicy
    from ..data.reference import load_selection, policies_dir

    if policy_path is None:
        policy_path = policies_dir(task_name) / load_selection(task_name)["expert"]["file"]
    policy = ActorPolicy(policy_path, stochastic=False)
    if policy.obs_dim != obs_dim:
        raise ValueError(f"policy {policy_path} takes {policy.obs_dim}-d observations, the task {task_name!r} "
                         f"has {obs_dim}")
    return policy
