"""The leaderboard against the archives it came from: every reference submission in leaderboard/submissions/ was
evaluated from runs that results/offline/ (MuJoCo) and results/gridworld/ (the grid world) keep, so the two records
of one run must agree, and a test holds them together (tests/test_agents/test_study_findings.py).

- `offline_submission_checks`: for every archived MuJoCo run and every submission of the same agent, dataset and
  gradient steps that lists the run's seed, that seed's returns must equal the run's evaluation.json.
- `gridworld_submission_checks`: for every grid-world submission and each of its seeds, some archived run of that
  agent, seed and budget (and the N, eta and k its name states) must reproduce the seed's returns when its
  policy.pt is evaluated as the submission was (episodes, num_envs). The grid world's submissions name no run, so
  the check searches; a policy that never leaves the start scores ~0 in every episode and so matches any such
  run: the check then says only that the archive holds a run with those returns.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

SUBMISSIONS = Path("leaderboard/submissions")
OFFLINE_ARCHIVE = Path("results/offline")
GRID_ARCHIVE = Path("results/gridworld")
RTOL = 1e-6  # the BC runs were re-evaluated after their submission: equal to 1e-8, not bit for bit
GRID_AGENTS = {"sac": "sac", "sac-oraclepatch": "oracle", "ravl": "ravl", "sac-n": "ravl"}  # SAC-N: RAVL, eta 0


def _agent(algorithm: str) -> str:
    """The algorithm's first word, lower case: "Oracle (SAC N=2, ...)" -> "oracle", "SAC-N (N=10) [...]" -> "sac-n"."""
    return algorithm.split("(")[0].split("[")[0].split()[0].lower()


def offline_submission_checks(archive: str | Path = OFFLINE_ARCHIVE, submissions_dir: str | Path = SUBMISSIONS
                              ) -> tuple[int, list[str]]:
    """(pairs compared, one message per disagreement) of the MuJoCo archive and the leaderboard."""
    from eor_envs.leaderboard.schema import load_submissions

    from .offline_archive import archived_runs

    subs = load_submissions(submissions_dir)
    compared, problems = 0, []
    for run in archived_runs(archive):
        spec, ev = run["spec"], run["evaluation"]
        steps = int(spec["epochs"]) * int(spec["updates_per_epoch"])
        for sub in subs:
            if (_agent(sub["algorithm"]), sub["dataset_id"], sub["training_budget"]["gradient_steps"]) != (
                    spec["algo"], spec["dataset_id"], steps) or int(spec["seed"]) not in sub["seeds"]:
                continue
            compared += 1
            theirs = np.asarray(sub["returns"][sub["seeds"].index(int(spec["seed"]))], dtype=float)
            ours = np.asarray(ev["returns"][0], dtype=float)
            if theirs.shape != ours.shape or not np.allclose(theirs, ours, rtol=RTOL, atol=0.0):
                problems.append(f"{run['name']}: its evaluation.json's returns differ from seed {spec['seed']}'s in "
                                f"the submission {sub['algorithm']!r} ({sub['dataset_id']})")
    return compared, problems


def _stated(algorithm: str) -> dict:
    """The settings a grid-world submission's name states: "RAVL (N=3, eta=1) [k=5]" -> N 3, eta 1.0, k 5."""
    out = {}
    for key, pattern, cast in (("num_critics", r"\bN=(\d+)", int), ("eta", r"\beta=([0-9.]+)", float),
                               ("k", r"\bk=(\d+)", int)):
        if m := re.search(pattern, algorithm):
            out[key] = cast(m.group(1))
    if _agent(algorithm) == "sac-n":
        out["eta"] = 0.0
    elif _agent(algorithm) in ("sac", "sac-oraclepatch"):
        out["num_critics"] = 2
    return out


def gridworld_submission_checks(archive: str | Path = GRID_ARCHIVE, submissions_dir: str | Path = SUBMISSIONS
                                ) -> tuple[int, list[str]]:
    """(seeds compared, one message per seed that no archived run reproduces) of the grid-world leaderboard."""
    from eor_envs.atomic import read_json
    from eor_envs.evaluation import evaluate
    from eor_envs.leaderboard.schema import load_submissions

    runs = [(p.parent, read_json(p)) for p in sorted(Path(archive).glob("*/spec.json"))
            if (p.parent / "policy.pt").is_file()]
    compared, problems = 0, []
    for sub in load_submissions(submissions_dir):
        if sub["track"] != "gridworld":
            continue
        agent, stated, budget = GRID_AGENTS.get(_agent(sub["algorithm"])), _stated(sub["algorithm"]), \
            sub["training_budget"]
        for i, seed in enumerate(sub["seeds"]):
            compared += 1
            want = np.asarray(sub["returns"][i], dtype=float)
            candidates = [d for d, spec in runs if spec["agent"] == agent and spec["seed"] == seed
                          and spec["epochs"] * spec["updates_per_epoch"] == budget["gradient_steps"]
                          and spec["epochs"] * spec["num_rollouts"] == budget["rollouts_collected"]
                          and all(spec.get(key) == value for key, value in stated.items())]
            closest = (np.inf, "")
            for run_dir in candidates:
                got = evaluate(str(run_dir / "policy.pt"), sub["eval_env_id"], episodes=sub["episodes"],
                               seeds=[seed], num_envs=sub["num_envs"]).returns[0]
                if np.allclose(got, want, rtol=RTOL, atol=RTOL):
                    break
                closest = min(closest, (float(np.abs(got - want).max()), run_dir.name))
            else:
                near = f" (closest: {closest[1]}, returns up to {closest[0]:.3g} apart)" if candidates else ""
                problems.append(f"{sub['algorithm']!r} seed {seed}: no archived run of {len(candidates)} with its "
                                f"agent, seed, budget and stated settings reproduces its returns{near}")
    return compared, problems
