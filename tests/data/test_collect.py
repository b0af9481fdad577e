"""Episode collection: whole episodes, seeded per episode, independent of how many envs run in parallel."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import eor_envs  # noqa: F401
from eor_envs.data.collect import collect_episodes, mujoco_state
from eor_envs.data.policies import GridNoisyOptimalPolicy, UniformRandomPolicy
from eor_envs.data.recipes import Recipe, Source, get_recipe, recipe_seed


def _collect(num_envs, n=200, env_id="Hopper-v5"):
    env = gym.make(env_id)
    return collect_episodes(lambda: gym.make(env_id), UniformRandomPolicy(env.action_space), n, seed=3,
                            num_envs=num_envs, state_fn=mujoco_state)


def test_episodes_do_not_depend_on_num_envs():
    a, b = _collect(1), _collect(5)
    assert [len(e) for e in a] == [len(e) for e in b]
    for ea, eb in zip(a, b, strict=True):
        assert ea.seed == eb.seed
        np.testing.assert_array_equal(np.array(ea.actions), np.array(eb.actions))
        np.testing.assert_array_equal(np.array(ea.infos["qpos"]), np.array(eb.infos["qpos"]))


def test_shortest_prefix_of_whole_episodes():
    eps = _collect(3, n=150)
    lengths = [len(e) for e in eps]
    assert sum(lengths) >= 150 and sum(lengths[:-1]) < 150
    assert all(e.terminations[-1] or e.truncations[-1] for e in eps)
    assert all(len(e.observations) == len(e) + 1 == len(e.infos["qvel"]) for e in eps)


def test_num_episodes_mode_and_bad_targets():
    pol = GridNoisyOptimalPolicy(0.5)
    eps = collect_episodes(lambda: gym.make("eor/GridWorld-v0"), pol, None, seed=0, num_envs=8, num_episodes=3)
    assert [len(e) for e in eps] == [30, 30, 30]
    with pytest.raises(ValueError, match="exactly one"):
        collect_episodes(lambda: gym.make("eor/GridWorld-v0"), pol, 10, seed=0, num_episodes=3)
    with pytest.raises(ValueError, match="positive"):
        collect_episodes(lambda: gym.make("eor/GridWorld-v0"), pol, 0, seed=0)


def test_noisy_optimal_beats_random_on_the_grid():
    def mean_return(policy):
        eps = collect_episodes(lambda: gym.make("eor/GridWorld-v0"), policy, None, 1, 16, num_episodes=64)
        return np.mean([sum(e.rewards) for e in eps])

    rand = UniformRandomPolicy(gym.make("eor/GridWorld-v0").action_space)
    assert mean_return(GridNoisyOptimalPolicy(1.0)) > 10 * max(mean_return(rand), 0.05)


def test_recipes():
    r = get_recipe("eor/gridworld/noisy-optimal-v0")
    assert r.env_id == "eor/GridWorld-v0" and r.num_transitions == 30_000 and r.seed == recipe_seed(r.dataset_id)
    assert get_recipe("eor/gridworld/random-v0").seed != r.seed
    with pytest.raises(ValueError, match="sum to 1"):
        Recipe("eor/gridworld/random-v0", "eor/GridWorld-v0", 10, 0, (Source("random", 0.5),), "x", "y")
    sizes = Recipe("eor/gridworld/random-v0", "eor/GridWorld-v0", 10, 0,
                   (Source("random", 1 / 3), Source("random", 2 / 3)), "x", "y").source_sizes()
    assert sizes == [3, 7]


def test_selection_and_recipes_of_policy_datasets(tmp_path, monkeypatch):
    """select_policies on two tiny checkpoints; the medium/mixed/medexp recipes follow from its file."""
    import json

    import torch

    from agents.online import OnlineConfig, actor_policy_file
    from agents.sac import SAC, SACConfig
    from eor_envs.data import reference

    pdir = tmp_path / "hopper"
    pdir.mkdir()
    cfg = OnlineConfig(task="hopper", total_steps=15, warmup_steps=5, checkpoint_every=5, hidden=16)
    ckpts = []
    for step in (5, 10, 15):
        sac = SAC(SACConfig(obs_dim=11, act_dim=3, hidden=16, layers=2), seed=step)
        torch.save(actor_policy_file(sac, cfg, step), pdir / f"actor_{step:07d}.pt")
        ckpts.append({"step": step, "file": f"actor_{step:07d}.pt", "random_actions": step <= 5})
    (pdir / "index.json").write_text(json.dumps({"config": {"checkpoint_every": 5, "warmup_steps": 5},
                                                 "checkpoints": ckpts}))
    monkeypatch.setattr(reference, "policies_dir", lambda task: pdir)
    sel = reference.select_policies("hopper", checkpoint_episodes=2, reference_episodes=3, progress=lambda m: None)
    assert sel["expert"]["step"] == 15 and sel["medium"]["step"] == 10  # the only non-random, non-final one
    assert json.loads((pdir / "selection.json").read_text()) == sel
    assert reference.reference_scores("eor/hopper/medium-v0") == (sel["ref_min_score"], sel["ref_max_score"])
    mixed = get_recipe("eor/hopper/mixed-v0")
    first = "policies/hopper/actor_0000005.pt"
    assert [(s.policy, s.share) for s in mixed.sources] == [("random", 0.5), (first, 0.5)]
    medexp = get_recipe("eor/hopper/medexp-v0")
    assert [s.policy for s in medexp.sources] == [f"policies/hopper/actor_{k:07d}.pt" for k in (10, 15)]
    assert medexp.source_sizes() == [50_000, 50_000]
    assert get_recipe("eor/hopper/medium-v0").sources[0].policy.endswith("actor_0000010.pt")
