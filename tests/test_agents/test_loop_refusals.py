"""What the model-based loop refuses, and what a refusal leaves behind: a resume under other settings, a damaged
or foreign checkpoint, an env the agent cannot act in, configs with values that would only fail deep in torch.
Every refusal is a ValueError naming the problem, and a finished run's files survive a refused resume."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest
from gymnasium.vector import AutoresetMode

import eor_envs  # noqa: F401
from agents.common.checkpoint import load_checkpoint, save_checkpoint
from agents.gridworld import GridRunSpec, run_gridworld
from agents.mbpo import MBPO, MBPOConfig
from agents.oracle_patch import OraclePatch
from agents.sac import SAC, SACConfig
from eor_envs.gridworld.core import DEFAULT_PARAMS

TINY = {"hidden": 16, "layers": 2, "num_rollouts": 64, "updates_per_epoch": 10, "diag_every": 1,
        "checkpoint_every": 1}


def _loop(sac_kw=None, mbpo_kw=None, hook=False, epochs=1):
    env = gym.make_vec("eor/GridWorldRolloutK5-v0", num_envs=32, vectorization_mode="vector_entry_point")
    agent = SAC(SACConfig(**{**dict(obs_dim=2, act_dim=2, hidden=8, layers=1, batch_size=16), **(sac_kw or {})}),
                seed=0)
    cfg = MBPOConfig(**{**dict(epochs=epochs, num_rollouts=32, updates_per_epoch=4, checkpoint_every=1),
                        **(mbpo_kw or {})})
    patch = OraclePatch(DEFAULT_PARAMS, 5) if hook else None
    return MBPO(agent, env, cfg, seed=0, patch_hook=patch)


@pytest.mark.parametrize("change, named", [
    ({"mbpo_kw": {"updates_per_epoch": 8}}, "updates_per_epoch (checkpoint 4, now 8)"),
    ({"sac_kw": {"lr": 1e-3}}, "lr (checkpoint 0.0003, now 0.001)"),  # Adam would have kept the old lr
    ({"sac_kw": {"num_critics": 3}}, "num_critics (checkpoint 2, now 3)"),
    ({"hook": True}, "a value-patch hook or its fields changed?"),
])
def test_a_resume_under_other_settings_is_refused_naming_them(tmp_path, change, named):
    _loop().run(tmp_path / "run")
    refused = _loop(epochs=2, **change)
    with pytest.raises(ValueError, match="differs from this run's|the checkpoint's buffer holds") as info:
        refused.run(tmp_path / "run")
    assert named in str(info.value)
    assert refused.epoch == 0 and len(refused.buffer) == 0  # nothing of the checkpoint was loaded
    _loop(epochs=2).run(tmp_path / "run")  # more epochs alone continue the run


def test_intervals_and_kept_trajectories_may_change_on_resume(tmp_path):
    _loop().run(tmp_path / "run")
    rows = _loop(epochs=2, mbpo_kw={"checkpoint_every": 5, "trajectories_kept": 3}).run(tmp_path / "run")
    assert [r["epoch"] for r in rows] == [2]


def test_an_intact_checkpoint_that_fails_to_load_is_not_called_damaged(tmp_path, monkeypatch):
    """Code that changed since the save (a class moved), a full disk, memory: the file is fine, and the message must
    not advise starting the run over."""
    import sys
    import types

    mod = types.ModuleType("eor_tmp_saved_mod")
    exec("class Thing:\n    pass\n", mod.__dict__)
    mod.Thing.__module__ = "eor_tmp_saved_mod"
    monkeypatch.setitem(sys.modules, "eor_tmp_saved_mod", mod)
    path = save_checkpoint(tmp_path / "checkpoint.pt", {"mbpo": mod.Thing()})
    monkeypatch.delitem(sys.modules, "eor_tmp_saved_mod")
    with pytest.raises(ModuleNotFoundError):
        load_checkpoint(path)


def test_a_foreign_or_damaged_checkpoint_is_named(tmp_path):
    path = save_checkpoint(tmp_path / "checkpoint.pt", [1, 2])
    with pytest.raises(ValueError, match=r"checkpoint.pt is not a run checkpoint \(no 'mbpo' in it; it holds list\)"):
        load_checkpoint(path, expect="mbpo")
    good = save_checkpoint(tmp_path / "good.pt", {"mbpo": {"note": "abc" * 50}})
    data = bytearray(good.read_bytes())
    data[data.index(b"abcabc") + 1] = 0xFF  # one flipped byte: the pickled text is no longer UTF-8
    (tmp_path / "flipped.pt").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="flipped.pt is damaged and cannot be loaded"):
        load_checkpoint(tmp_path / "flipped.pt")


def test_a_damaged_checkpoint_leaves_a_finished_grid_run_as_it_was(tmp_path):
    spec = GridRunSpec(agent="sac", epochs=1, **TINY)
    run = run_gridworld(spec, tmp_path, resume=False)
    before = {n: (run / n).read_bytes() for n in ("spec.json", "policy.pt", "critics.pt", "history.pt")}
    ckpt = run / "checkpoint.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:1000])
    with pytest.raises(ValueError, match="checkpoint.pt is damaged"):
        run_gridworld(dataclasses.replace(spec, epochs=2), tmp_path, resume=True)
    assert {n: (run / n).read_bytes() for n in before} == before


@pytest.mark.parametrize("bad", [{"num_critics": 1, "eta": 1.0, "agent": "sac"}, {"hidden": 0}, {"k": 0},
                                 {"lr": float("nan")}])
def test_a_refused_grid_spec_writes_nothing(tmp_path, bad):
    with pytest.raises(ValueError):
        run_gridworld(GridRunSpec(**{**dict(agent="sac", epochs=1, **TINY), **bad}), tmp_path / "out", resume=False)
    assert not (tmp_path / "out").exists()


class _Pendulum:
    """A vector env of the wrong kind for the loop, built by Gymnasium itself."""

    @staticmethod
    def make(n=4, **kw):
        return gym.make_vec("Pendulum-v1", num_envs=n, vectorization_mode="sync", **kw)


def test_an_env_the_agent_cannot_act_in_is_refused():
    agent = SAC(SACConfig(obs_dim=3, act_dim=1, hidden=8, layers=1), seed=0)
    cfg = MBPOConfig(num_rollouts=4)
    with pytest.raises(ValueError, match=r"the env's action space is Discrete\(2\)"):
        MBPO(agent, gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode="sync"), cfg)
    with pytest.raises(ValueError, match="the env autoresets"):
        MBPO(agent, _Pendulum.make(), cfg)
    off = {"autoreset_mode": AutoresetMode.DISABLED}
    with pytest.raises(ValueError, match=r"the env's actions lie in \[-2.0, 2.0\], the agent's in \[-1.0, 1.0\]"):
        MBPO(agent, _Pendulum.make(vector_kwargs=off), cfg)
    wrong_size = SAC(SACConfig(obs_dim=2, act_dim=1, hidden=8, layers=1, max_action=2.0), seed=0)
    with pytest.raises(ValueError, match="the agent's obs_dim is 2, the env's 3"):
        MBPO(wrong_size, _Pendulum.make(vector_kwargs=off), cfg)


def test_an_env_that_clips_actions_itself_is_accepted():
    """Gymnasium's ClipAction widens the action space to +-inf: any action the agent gives is fine."""
    from gymnasium.wrappers.vector import ClipAction

    env = ClipAction(gym.make_vec("eor/GridWorldRolloutK5-v0", num_envs=8, vectorization_mode="vector_entry_point"))
    agent = SAC(SACConfig(obs_dim=2, act_dim=2, hidden=8, layers=1, batch_size=8), seed=0)
    assert MBPO(agent, env, MBPOConfig(num_rollouts=8)).collect()["rollout_transitions"] == 8 * 5


def test_a_patch_hook_for_another_k_is_refused():
    env = gym.make_vec("eor/GridWorldRolloutK5-v0", num_envs=8, vectorization_mode="vector_entry_point")
    agent = SAC(SACConfig(obs_dim=2, act_dim=2, hidden=8, layers=1), seed=0)
    with pytest.raises(ValueError, match="the value-patch hook is for rollouts of k = 10, the env's are of k = 5"):
        MBPO(agent, env, MBPOConfig(num_rollouts=8), patch_hook=OraclePatch(DEFAULT_PARAMS, 10))


def test_an_env_that_never_truncates_is_stopped(monkeypatch):
    import agents.mbpo

    monkeypatch.setattr(agents.mbpo, "MAX_ROLLOUT_STEPS", 50)
    agent = SAC(SACConfig(obs_dim=3, act_dim=1, hidden=8, layers=1, max_action=2.0), seed=0)
    env = _Pendulum.make(vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED})  # 200 steps before truncation
    with pytest.raises(ValueError, match="4 rollouts still running after 50 steps"):
        MBPO(agent, env, MBPOConfig(num_rollouts=4)).collect()


@pytest.mark.parametrize("kw, named", [
    ({"eta": float("inf"), "num_critics": 3}, "eta must be a finite number >= 0, got inf"),
    ({"eta": float("nan"), "num_critics": 1}, "eta must be a finite number >= 0, got nan"),
    ({"lr": float("nan")}, "lr must be a finite number > 0"),
    ({"num_critics": 2.5}, "num_critics must be an integer >= 1, got float 2.5"),
    ({"batch_size": True}, "batch_size must be an integer >= 1, got bool True"),
    ({"max_action": 0.0}, "max_action must be a finite number > 0"),
    ({"device": "gpu"}, "device must be a torch device"),
    ({"target_entropy": float("nan")}, "target_entropy must be a finite number, got nan"),
    ({"auto_alpha": 1}, "auto_alpha must be True or False"),
])
def test_sac_configs_name_a_bad_field(kw, named):
    with pytest.raises(ValueError, match=named.replace("(", r"\(").replace(")", r"\)")):
        SACConfig(obs_dim=2, act_dim=2, **kw)


@pytest.mark.parametrize("kw, named", [({"epochs": 2.5}, "epochs must be an integer >= 0, got float 2.5"),
                                       ({"trajectories_kept": -1}, "trajectories_kept must be >= 0, got -1"),
                                       ({"real_ratio": float("nan")}, "real_ratio must be a finite number")])
def test_mbpo_configs_name_a_bad_field(kw, named):
    with pytest.raises(ValueError, match=named):
        MBPOConfig(**kw)

