"""Fixtures of the learned-model tests: a tiny Hopper-v5 random-action dataset and a tiny model.

The dataset is written with `minari.create_dataset_from_buffers` in the eor layout (infos carry
qpos/qvel at every observation) into the per-test `MINARI_DATASETS_PATH`; the model (small
hidden layers, a few epochs) is trained once per session on those same transitions.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
import torch

DATASET_ID = "eor/hopper/random-v0"
OTHER_DATASET_ID = "eor/hopper/medium-v0"

torch.set_num_threads(1)


def hopper_episodes(num_transitions: int = 600, seed: int = 0) -> list[dict]:
    """Random-action Hopper-v5 episodes (whole episodes) with qpos/qvel at each observation."""
    env = gym.make("Hopper-v5")
    env.action_space.seed(seed)
    episodes, total, ep = [], 0, 0
    while total < num_transitions:
        obs, _ = env.reset(seed=seed * 1000 + ep)
        data = env.unwrapped.data
        rec = {"observations": [obs], "actions": [], "rewards": [], "terminations": [], "truncations": [],
               "qpos": [data.qpos.copy()], "qvel": [data.qvel.copy()]}
        done = False
        while not done:
            a = env.action_space.sample()
            obs, r, term, trunc, _ = env.step(a)
            for key, val in (("observations", obs), ("actions", a), ("rewards", r), ("terminations", term),
                             ("truncations", trunc), ("qpos", data.qpos.copy()), ("qvel", data.qvel.copy())):
                rec[key].append(val)
            done = term or trunc
        episodes.append({k: np.asarray(v) for k, v in rec.items()})
        total += len(rec["actions"])
        ep += 1
    env.close()
    return episodes


def write_minari_dataset(dataset_id: str, episodes: list[dict]) -> None:
    """Write `episodes` as a Minari dataset under $MINARI_DATASETS_PATH."""
    import minari
    from minari.data_collector import EpisodeBuffer

    buffers = [EpisodeBuffer(id=i, observations=e["observations"], actions=e["actions"],
                             rewards=list(e["rewards"]), terminations=list(e["terminations"]),
                             truncations=list(e["truncations"]), infos={"qpos": e["qpos"], "qvel": e["qvel"]})
               for i, e in enumerate(episodes)]
    minari.create_dataset_from_buffers(dataset_id, buffers, env="Hopper-v5", algorithm_name="random",
                                       author="eor tests", author_email="eor@example.com",
                                       code_permalink="https://example.com/eor", ref_min_score=0.0,
                                       ref_max_score=1.0, eval_env="Hopper-v5",
                                       description="tiny random-action Hopper-v5 set for tests")


@pytest.fixture(scope="session")
def episodes():
    return hopper_episodes(600, seed=0)


@pytest.fixture(scope="session")
def other_episodes():
    return hopper_episodes(300, seed=1)


@pytest.fixture
def dataset(episodes):
    """The tiny dataset, built in this test's Minari root; returns its id."""
    write_minari_dataset(DATASET_ID, episodes)
    return DATASET_ID


@pytest.fixture(scope="session")
def tiny_model(episodes, tmp_path_factory):
    """Path of a tiny model (7 members of 2x32) trained for 3 epochs on the tiny dataset."""
    from eor_envs.learned.datasets import load_transitions, transitions_checksum
    from eor_envs.learned.model_file import save_model
    from eor_envs.learned.training import train_ensemble

    root = tmp_path_factory.mktemp("model_session_datasets")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        write_minari_dataset(DATASET_ID, episodes)
        tr = load_transitions(DATASET_ID)
    result = train_ensemble(tr, TINY_CONFIG)
    path = tmp_path_factory.mktemp("models") / "tiny.pt"
    save_model(path, result.model, DATASET_ID, transitions_checksum(tr), {"epochs": len(result.history)})
    assert os.path.exists(path)
    return path


def _tiny_config():
    from eor_envs.learned.training import TrainConfig
    return TrainConfig(hidden=(32, 32), weight_decays=(2.5e-5, 5e-5, 1e-4), max_epochs=3, batch_size=64)


TINY_CONFIG = _tiny_config()


# A tiny `eor train` run: 2 epochs of 5 updates, evaluated and probed briefly (tests of agents.offline).
TINY_RUN = {"epochs": 2, "updates_per_epoch": 5, "eval_every": 1, "eval_episodes": 2, "hidden": 32,
            "probe_starts": 4, "probe_horizon": 10}


def tiny_offline_spec(algo: str, tiny_model, **kw):
    """An OfflineSpec of `algo` on the tiny dataset (and the tiny model where it has one), `kw` overriding."""
    from agents.offline import OfflineSpec

    extra = {"num_rollouts": 16} if algo in ("ravl", "mopo", "mbpo", "oracle") else {}
    if algo in ("ravl", "mopo", "mbpo"):
        extra["model_path"] = str(tiny_model)
    if algo in ("ravl", "edac", "sac-n"):
        extra["num_critics"] = 3
    return OfflineSpec(algo, DATASET_ID, **{**TINY_RUN, **extra, **kw})


def metric_rows(run) -> list[dict]:
    """A run's metrics.csv rows without its timings (which differ between identical runs)."""
    import csv
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s", "collect_s")} for r in csv.DictReader(f)]
