"""The leaderboard against the archives it came from: every reference submission in leaderboard/submissions/ was
evaluated from runs that results/offline/ (MuJoCo) and results/gridworld/ (the grid world) keep, so the two records
of one run must agree, and a test holds them together (tests/test_agents/test_study_findings.py).

- `offline_submission_checks`: for every archived MuJoCo run and every submission of the same agent, dataset and
  gradient steps that lists the run's seed, that seed's returns must equal the run's evaluation.json.
- `gridworld_submission_checks`: results/gridworld/submission_sources.json names, for every grid-world submission,
  the archived run of each of its seeds (a list in the order of the submission's seeds). That run's spec must have
  the submission's agent, seed and budget and the N, eta and k its name states, and its policy.pt, evaluated as the
  submission was (episodes, num_envs), must give the seed's returns again. The runs are named, not searched for:
  a policy that never leaves the start scores ~0 in every episode, so returns alone would match many runs.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

SUBMISSIONS = Path("leaderboard/submissions")
OFFLINE_ARCHIVE = Path("results/offline")
GRID_ARCHIVE = Path("results/gridworld")
SOURCES = "submission_sources.json"  # in GRID_ARCHIVE: submission file name -> its seeds' run names
RTOL = 1e-6  # the BC runs were re-evaluated after their submission: equal to 1e-8, not bit for bit
GRID_AGENTS = {"sac": "sac", "sac-oraclepatch": "oracle", "ravl": "ravl", "sac-n": "ravl"}  # SAC-N: RAVL, eta 0


def _agent(algorithm: str) -> str:
    """The algorithm's first word, lower case: "Oracle (SAC N=2, ...)" -> "oracle", "SAC-N (N=10) [...]" -> "sac-n"."""
    return algorithm.split("(")[0].split("[")[0].split()[0].lower()


def offline_submission_checks(archive: str | Path = OFFLINE_ARCHIVE, submissions_dir: str | Path = SUBMISSIONS
                              ) -> tuple[int, list[str]]:
    """(pairs compared, one message per disagreement) of the MuJoCo archive and the leaderboard."""
    from eor_envs.leaderboard.files import load_submissions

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


# what a reference grid-world submission's name leaves unsaid is the run spec's default (width 64, 5 epochs
# retained, auto alpha, ...): these fields of GridRunSpec, with its defaults
UNSTATED = ("hidden", "buffer_retain_epochs", "alpha", "soft_patch", "target_entropy", "bf16", "patch_every")


def _unstated_defaults() -> dict:
    from dataclasses import fields

    from .gridworld import GridRunSpec

    return {f.name: f.default for f in fields(GridRunSpec) if f.name in UNSTATED}


def _stated(algorithm: str) -> dict:
    """The settings a grid-world submission's name states: "RAVL (N=3, eta=1) [k=5, w256]" -> N 3, eta 1.0, k 5,
    width 256; "[k=10, retain 50]" -> buffer_retain_epochs 50; "[alpha 0.1 fixed]" -> alpha 0.1."""
    out = {}
    for key, pattern, cast in (("num_critics", r"\bN=(\d+)", int), ("eta", r"\beta=([0-9.]+)", float),
                               ("k", r"\bk=(\d+)", int), ("hidden", r"\bw(\d+)\b", int),
                               ("buffer_retain_epochs", r"\bretain (\d+)\b", int),
                               ("alpha", r"\balpha ([0-9.]+) fixed\b", float)):
        if m := re.search(pattern, algorithm):
            out[key] = cast(m.group(1))
    if _agent(algorithm) == "sac-n":
        out["eta"] = 0.0
    elif _agent(algorithm) in ("sac", "sac-oraclepatch"):
        out["num_critics"] = 2
    return out


def _reproduces(run_dir: Path, sub: dict, seed: int) -> tuple[bool, float]:
    """(whether run_dir's policy.pt, evaluated as `sub` was, gives seed's returns again, the largest difference)."""
    from eor_envs.evaluation import evaluate

    want = np.asarray(sub["returns"][sub["seeds"].index(seed)], dtype=float)
    got = evaluate(str(run_dir / "policy.pt"), sub["eval_env_id"], episodes=sub["episodes"], seeds=[seed],
                   num_envs=sub["num_envs"]).returns[0]
    return bool(np.allclose(got, want, rtol=RTOL, atol=RTOL)), float(np.abs(got - want).max())


def _disagreement(spec: dict, sub: dict, seed: int) -> str | None:
    """What of `sub`'s agent, seed, budget and stated settings the run's spec contradicts (None: nothing)."""
    budget, agent = sub["training_budget"], GRID_AGENTS.get(_agent(sub["algorithm"]))
    wanted = {"agent": agent, "seed": seed, **_unstated_defaults(), **_stated(sub["algorithm"])}
    for key, value in wanted.items():
        if spec.get(key) != value:
            return f"its {key} is {spec.get(key)!r}, not {value!r}"
    steps, rollouts = spec["epochs"] * spec["updates_per_epoch"], spec["epochs"] * spec["num_rollouts"]
    if (steps, rollouts) != (budget["gradient_steps"], budget["rollouts_collected"]):
        return f"its budget is {steps} gradient steps and {rollouts} rollouts, not the submission's"
    return None


def gridworld_submission_checks(archive: str | Path = GRID_ARCHIVE, submissions_dir: str | Path = SUBMISSIONS
                                ) -> tuple[int, list[str]]:
    """(seeds compared, one message per problem) of the grid-world leaderboard and the archive's
    submission_sources.json, which names the run of each seed of each grid-world submission."""
    from eor_envs.atomic import read_json
    from eor_envs.leaderboard.files import file_name, load_submissions

    archive = Path(archive)
    sources_path = archive / SOURCES
    sources = read_json(sources_path) if sources_path.is_file() else {}
    if not isinstance(sources, dict):
        return 0, [f"{sources_path} must hold an object: submission file name -> its seeds' run names"]
    compared, problems, named = 0, [], set()
    for sub in load_submissions(submissions_dir):
        if sub["track"] != "gridworld":
            continue
        name = file_name(sub)
        named.add(name)
        runs = sources.get(name)
        if not isinstance(runs, list) or len(runs) != len(sub["seeds"]):
            problems.append(f"{name}: {sources_path} must list one run per seed {sub['seeds']}, got {runs!r}")
            continue
        for seed, run in zip(sub["seeds"], runs, strict=True):
            compared += 1
            run_dir = archive / str(run)
            if not isinstance(run, str) or Path(run).name != run:
                problems.append(f"{name} seed {seed}: {run!r} is not the name of a run directory in {archive}")
            elif not (run_dir / "spec.json").is_file() or not (run_dir / "policy.pt").is_file():
                problems.append(f"{name} seed {seed}: {run_dir} holds no archived run (spec.json and policy.pt)")
            elif why := _disagreement(read_json(run_dir / "spec.json"), sub, seed):
                problems.append(f"{name} seed {seed}: {run} cannot be its run: {why}")
            elif not (found := _reproduces(run_dir, sub, seed))[0]:
                problems.append(f"{name} seed {seed}: {run}'s policy.pt does not give its returns again "
                                f"(up to {found[1]:.3g} apart)")
    problems += [f"{sources_path} names {name}, which is not a grid-world submission" for name in sorted(set(sources)
                                                                                                        - named)]
    return compared, problems
