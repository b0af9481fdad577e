"""evaluate() on the grid world: reference policies score 100 / ~0, seeding is deterministic, every
policy form works, and bad input is refused with a clear ValueError."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from eor_envs.evaluation import EPISODE_SEED_STRIDE, as_policy, evaluate, normalize, reference_scores
from eor_envs.gridworld import normalized_score, optimal_policy

GRID = "eor/GridWorld-v0"


def _mean_and_se(result):
    x = result.normalized_scores.ravel()
    return x.mean(), x.std(ddof=1) / np.sqrt(x.size)


def test_optimal_policy_scores_100():
    r = evaluate(optimal_policy, GRID, episodes=2000, seeds=[0, 1])
    mean, se = _mean_and_se(r)
    assert abs(mean - 100.0) < 4 * se + 1e-9, (mean, se)
    assert se < 0.5  # the test has power: a policy 2 points off would fail


def test_uniform_random_policy_scores_about_0():
    rng = np.random.default_rng(123)
    r = evaluate(lambda obs: rng.uniform(-1, 1, size=obs.shape), GRID, episodes=2000, seeds=[0, 1])
    mean, se = _mean_and_se(r)
    assert abs(mean) < 4 * se + 0.05, (mean, se)


def test_scores_use_the_grid_world_normalization():
    r = evaluate(optimal_policy, GRID, episodes=8, seeds=[3])
    np.testing.assert_allclose(r.normalized_scores, normalized_score(r.returns), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.normalized_scores, normalize(r.returns, reference_scores(GRID, None)))
    assert r.returns.shape == (1, 8) and np.all((r.returns > 0) & (r.returns <= 30))


def test_seeded_runs_are_reproducible_and_seeds_differ():
    a = evaluate(optimal_policy, GRID, episodes=16, seeds=[0, 7])
    b = evaluate(optimal_policy, GRID, episodes=16, seeds=[0, 7])
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.allclose(a.returns[0], a.returns[1])
    c = evaluate(optimal_policy, GRID, episodes=16, seeds=[7])
    np.testing.assert_array_equal(c.returns[0], a.returns[1])  # a seed's episodes do not depend on the others


def test_waves_cover_every_episode_once():
    """num_envs below episodes runs waves (the last one partial); each wave is seeded with its first
    episode's seed, so a wave of 3 starting at episode 3 equals a fresh run seeded there."""
    r = evaluate(optimal_policy, GRID, episodes=7, seeds=[2], num_envs=3)
    assert r.returns.shape == (1, 7) and r.num_envs == 3 and np.isfinite(r.returns).all()
    from eor_envs.evaluation import make_vector_env, run_episodes
    env = make_vector_env(GRID, 3)
    again = run_episodes(as_policy(optimal_policy), env, 2 * EPISODE_SEED_STRIDE + 3, 3)
    np.testing.assert_array_equal(again, r.returns[0, 3:6])


class _Actor:
    def act(self, obs):
        return optimal_policy(obs)


class _SB3Like:
    def predict(self, obs, deterministic=False):
        assert deterministic is True
        return optimal_policy(obs), None


class _TorchReturning:
    def __call__(self, obs):
        torch = pytest.importorskip("torch")
        return torch.as_tensor(optimal_policy(obs))


@pytest.mark.parametrize("policy", [optimal_policy, _Actor(), _SB3Like(), _TorchReturning(),
                                    "eor_envs.gridworld.values:optimal_policy",
                                    "my_agent:ACTOR"], ids=lambda p: type(p).__name__)
def test_every_policy_form_scores_like_the_callable(policy, tmp_path, monkeypatch):
    # "module:attr" of a user's own module on sys.path (not of this test file: whether `tests` imports as a
    # package depends on how pytest was started)
    (tmp_path / "my_agent.py").write_text(
        "from eor_envs.gridworld import optimal_policy\n\n"
        "class Actor:\n    def act(self, obs):\n        return optimal_policy(obs)\n\nACTOR = Actor()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    expected = evaluate(optimal_policy, GRID, episodes=5, seeds=[0, 1]).returns
    np.testing.assert_allclose(evaluate(policy, GRID, episodes=5, seeds=[0, 1]).returns, expected)


def test_one_policy_per_seed():
    rng = np.random.default_rng(0)
    rand = lambda obs: rng.uniform(-1, 1, size=obs.shape)  # noqa: E731
    r = evaluate([optimal_policy, rand], GRID, episodes=50, seeds=[0, 1])
    assert r.seed_means[0] > 90 and r.seed_means[1] < 10
    with pytest.raises(ValueError, match="2 policies for 3 seeds"):
        evaluate([optimal_policy, rand], GRID, episodes=5, seeds=[0, 1, 2])


def test_eor_agent_checkpoint(tmp_path):
    torch = pytest.importorskip("torch")
    sac_mod = pytest.importorskip("agents.sac")
    from agents.common.checkpoint import save_checkpoint
    torch.set_num_threads(1)
    sac = sac_mod.SAC(sac_mod.SACConfig(obs_dim=2, act_dim=2, hidden=16, layers=2), seed=3)
    path = save_checkpoint(tmp_path / "agent.pt", sac.state_dict())
    from_file = evaluate(str(path), GRID, episodes=4, seeds=[0])
    direct = evaluate(sac, GRID, episodes=4, seeds=[0])
    np.testing.assert_allclose(from_file.returns, direct.returns)
    wrapped = save_checkpoint(tmp_path / "mbpo.pt", {"mbpo": {"agent": sac.state_dict()}, "extra": {}})
    np.testing.assert_allclose(evaluate(wrapped, GRID, episodes=4, seeds=[0]).returns, direct.returns)
    actor_file = save_checkpoint(tmp_path / "actor.pt", {  # the shipped behaviour-policy format
        "format": "eor-actor-v1", "obs_dim": 2, "act_dim": 2, "hidden": 16, "layers": 2, "max_action": 1.0,
        "actor": sac.actor.state_dict()})
    np.testing.assert_allclose(evaluate(actor_file, GRID, episodes=4, seeds=[0]).returns, direct.returns)
    junk = save_checkpoint(tmp_path / "junk.pt", {"weights": 1})
    with pytest.raises(ValueError, match="holds no eor SAC agent"):
        evaluate(junk, GRID, episodes=2)
    # the right keys, the wrong contents: named with the file, not a TypeError / KeyError / state_dict error
    for name, obj, words in (
            ("cfg.pt", {"config": {"obs_dim": 2}, "actor": {}, "critic": {}}, "agent config or actor weights"),
            ("weights.pt", {**sac.state_dict(), "actor": {}}, "agent config or actor weights"),
            ("actor1.pt", {"format": "eor-actor-v1", "act_dim": 2, "actor": {}}, "record lacks 'obs_dim'")):
        bad = save_checkpoint(tmp_path / name, obj)
        with pytest.raises(ValueError, match=f"{name} is not a usable eor checkpoint: .*{words}"):
            evaluate(bad, GRID, episodes=2)
    # a policy for another env: named with its input size and the env it was trained on, not a matmul error
    hopper = sac_mod.SAC(sac_mod.SACConfig(obs_dim=11, act_dim=3, hidden=16, layers=2), seed=3)
    other = save_checkpoint(tmp_path / "policy.pt", hopper.policy_file(gym_id="Hopper-v5", epoch=1))
    with pytest.warns(UserWarning, match="trained on Hopper-v5"), \
            pytest.raises(ValueError, match=r"policy.pt is a policy for observations of size 11 \(it was trained on "
                                            r"Hopper-v5\); this env's observations have shape \(2,\)") as info:
        evaluate(other, GRID, episodes=2)
    assert "the policy raised" not in str(info.value)  # eor's own check, not an error of the user's code
    # another env with the same sizes (Walker2d-v5 / HalfCheetah-v5 in MuJoCo): nothing fails, so eor warns
    seen = save_checkpoint(tmp_path / "elsewhere.pt", sac.policy_file(gym_id="eor/GridWorldRolloutK5-v0", epoch=1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a grid-world rollout env's policy on eor/GridWorld-v0: no warning
        evaluate(seen, GRID, episodes=2)
    other_env = save_checkpoint(tmp_path / "other.pt", sac.policy_file(gym_id="Walker2d-v5", epoch=1))
    with pytest.warns(UserWarning, match="trained on Walker2d-v5, and is evaluated on eor/GridWorld-v0"):
        evaluate(other_env, GRID, episodes=2)


@pytest.mark.parametrize("dtype", ["float32", "float64", "bfloat16"])
def test_a_torch_module_is_a_policy(dtype):
    """`net(obs)` with numpy observations fails inside torch; eor hands a module a tensor of its own dtype."""
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(2, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2), torch.nn.Tanh())
    net = net.to(getattr(torch, dtype))
    by_hand = lambda obs: net(torch.as_tensor(obs, dtype=getattr(torch, dtype))).detach().double().numpy()  # noqa: E731
    # (bfloat16: NumPy has no such dtype, so the module's actions come back as float64, which holds them exactly)
    np.testing.assert_array_equal(evaluate(net, GRID, episodes=4).returns, evaluate(by_hand, GRID, episodes=4).returns)


def test_a_torch_module_with_predict_is_called_through_predict():
    """SB3's `model.policy` is a module whose forward samples (and returns a tuple in the actor-critic ones):
    its documented deterministic form, `predict(obs, deterministic=True)`, is what evaluation calls."""
    torch = pytest.importorskip("torch")

    class SB3LikePolicy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = torch.nn.Linear(2, 2)

        def forward(self, obs):  # SB3's ActorCriticPolicy.forward: (actions, values, log_prob), sampled
            return self.net(obs) + torch.randn(obs.shape), None, None

        def predict(self, obs, deterministic=False):
            assert deterministic
            return optimal_policy(obs), None

    np.testing.assert_array_equal(evaluate(SB3LikePolicy(), GRID, episodes=4).returns,
                                  evaluate(optimal_policy, GRID, episodes=4).returns)

    class OwnPredict(torch.nn.Module):  # a user's helper named predict, without SB3's `deterministic`: a module
        def forward(self, obs):
            return torch.as_tensor(optimal_policy(obs.numpy()))

        def predict(self, obs):
            return self(obs)

    np.testing.assert_allclose(evaluate(OwnPredict(), GRID, episodes=4).returns,  # float32 observations
                               evaluate(optimal_policy, GRID, episodes=4).returns, rtol=1e-6)


def test_the_cli_shows_the_traceback_with_eor_traceback(tmp_path, monkeypatch, capsys):
    from eor_envs.cli import main

    (tmp_path / "my_raise.py").write_text("def policy(obs):\n    raise KeyError('scale')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    argv = ["evaluate", "--policy", "my_raise:policy", "--env", GRID, "--episodes", "2", "--no-progress"]
    assert main(argv) == 2
    assert "(EOR_TRACEBACK=1 shows where it was raised)" in capsys.readouterr().err
    monkeypatch.setenv("EOR_TRACEBACK", "1")
    with pytest.raises(ValueError, match="the policy raised KeyError") as info:
        main(argv)
    assert isinstance(info.value.__cause__, KeyError)


def test_the_cli_notes_a_result_too_large_to_submit(tmp_path, capsys):
    from eor_envs.cli import main

    argv = ["evaluate", "--policy", "eor_envs.gridworld:optimal_policy", "--env", GRID, "--episodes", "2",
            "--no-progress", "--seeds", *map(str, range(101))]
    assert main(argv) == 0
    assert ("note: 101 seeds x 2 episodes is more than a leaderboard submission holds (100 seeds, 100,000 "
            "episodes in all)") in capsys.readouterr().err
    assert main(argv[:-100]) == 0 and "note:" not in capsys.readouterr().err


def test_an_error_in_the_users_policy_is_named_as_theirs(tmp_path, monkeypatch, capsys):
    from eor_envs.cli import main
    from eor_envs.policy_forms import PolicyError

    (tmp_path / "my_bugs.py").write_text("class Agent:\n    def act(self, obs):\n        cfg = {}\n"
                                         "        return obs * cfg['scale']\n\nagent = Agent()\n")
    (tmp_path / "my_typo.py").write_text("def policy(obs)\n    return obs\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PolicyError, match=r"the policy raised KeyError: 'scale' \(my_bugs.py, line 4, in act\) when "
                                          r"called with observations of shape \(2, 2\)") as info:
        evaluate("my_bugs:agent", GRID, episodes=2)
    assert isinstance(info.value.__cause__, KeyError)  # the user's own exception, chained for EOR_TRACEBACK=1
    with pytest.raises(PolicyError, match=r"cannot import module 'my_typo' .* it raised SyntaxError: .*\(my_typo.py, "
                                          r"line 1\)"):
        evaluate("my_typo:policy", GRID, episodes=2)
    pytest.importorskip("torch")  # an error raised inside torch names the user's line that called it, not torch's
    (tmp_path / "my_net.py").write_text("import torch\nnet = torch.nn.Linear(3, 2)\n\n"
                                        "def policy(obs):\n    return net(torch.as_tensor(obs, dtype=torch.float32))\n")
    with pytest.raises(PolicyError, match=r"the policy raised RuntimeError: .*\(my_net.py, line 5, in policy\)"):
        evaluate("my_net:policy", GRID, episodes=2)
    assert main(["evaluate", "--policy", "my_bugs:agent", "--env", GRID, "--episodes", "2", "--no-progress"]) == 2
    assert "eor evaluate: error: the policy raised KeyError: 'scale' (my_bugs.py" in capsys.readouterr().err


def test_a_file_that_is_no_checkpoint_is_named_so(tmp_path):
    code = tmp_path / "my_agent.py"
    code.write_text("def policy(obs):\n    return obs\n")
    with pytest.raises(ValueError, match=r"my_agent.py is a Python file, not a checkpoint: give a policy in your "
                                         r"own code as 'module:attr' \(e.g. 'my_agent:policy'"):
        evaluate(str(code), GRID, episodes=2)
    junk = tmp_path / "junk.pt"
    junk.write_text("garbage\n")
    with pytest.raises(ValueError, match=r"junk.pt is not a torch checkpoint \(eor's policy.pt or checkpoint.pt\); "
                                         r"the policy forms"):
        evaluate(str(junk), GRID, episodes=2)


@pytest.mark.parametrize("kwargs, message", [
    ({"env_id": "eor/GridWorldRollout-v0"}, "training env"),
    ({"env_id": "eor/HopperOracle-v0"}, "training env"),
    ({"env_id": None}, "give env_id, dataset_id or both"),
    ({"dataset_id": "eor/hopper/medium-v0"}, "evaluated on 'Hopper-v5'"),
    ({"dataset_id": "hopper-medium"}, "dataset_id must look like"),
    ({"episodes": 0}, "episodes must be"),
    ({"episodes": 2.5}, "episodes must be"),
    ({"seeds": []}, "seeds must not be empty"),
    ({"seeds": [1, 1]}, "distinct"),
    ({"seeds": [-1]}, "seeds must be integers"),
    ({"seeds": [True]}, "seeds must be integers"),
    ({"seeds": None}, "seeds must be an integer or a list of integers, got NoneType"),
    ({"seeds": True}, "seeds must be an integer or a list"),
    ({"num_envs": 11}, "num_envs must be"),
    ({"num_envs": 2.5}, "num_envs must be"),
    ({"num_envs": True}, "num_envs must be"),
    ({"env_id": None, "dataset_id": "eor/gridworld/nope-v0"}, "unknown eor dataset id"),
    ({"env_id": "NoSuchEnv-v9"}, "unknown env id"),
    ({"env_id": "CartPole-v1"}, "eor evaluates on its suite's real envs only"),
    ({"env_id": "Hopper-v4"}, r"'Hopper-v4': eor evaluates on its suite's real envs only, one of eor/GridWorld-v0, "
                              r"Hopper-v5, HalfCheetah-v5, Walker2d-v5"),
])
def test_bad_arguments_are_refused(kwargs, message):
    args = {"env_id": GRID, "episodes": 10, "seeds": [0], **kwargs}
    with pytest.raises(ValueError, match=message):
        evaluate(optimal_policy, **args)


@pytest.mark.parametrize("policy, message", [
    (lambda obs: np.zeros((len(obs), 3)), "shape"),
    (lambda obs: np.zeros(2), "shape"),
    (lambda obs: np.full(obs.shape, np.nan), "non-finite"),
    (lambda obs: {"a": obs}, r"policy returned dict, not an array of actions \[n, 2\]"),
    (lambda obs: None, r"policy returned None, not an array of actions \[n, 2\] \(a missing `return`\?\)"),
    (lambda obs: np.ones(obs.shape, bool), "its dtype is bool; actions are real numbers"),
    (lambda obs: obs + 1j, "its dtype is complex128"),
    (lambda obs: np.full(obs.shape, "0.5"), "its dtype is <U3"),
    (lambda obs: np.full(obs.shape, "0.5", dtype=object), "its dtype is object"),  # astype would parse "0.5"
    (lambda obs: np.full(obs.shape, None), "its dtype is object"),  # not "non-finite"
    (".my_agent:policy", "a relative module name cannot be imported here"),
    (np.ndarray, r"ndarray is a class, not a policy: give an instance"),
    (lambda obs: np.full(obs.shape, 1e300), "beyond the float32 range"),
    (42, "not a policy"),
    ("no_such_module_xyz:f", "cannot import"),
    ("eor_envs.gridworld.values:nothing_here", "has no attribute"),
    ("not-a-spec", "module:attr"),
])
def test_bad_policies_are_refused(policy, message):
    with pytest.raises(ValueError, match=message):
        evaluate(policy, GRID, episodes=2)


def test_result_json_round_trip():
    r = evaluate(optimal_policy, GRID, "eor/gridworld/random-v0", episodes=3, seeds=[0, 1])
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["seeds"] == [0, 1] and d["dataset_id"] == "eor/gridworld/random-v0" and d["num_envs"] == 3
    np.testing.assert_array_equal(np.array(d["returns"]), r.returns)
    assert "normalized score" in r.summary()


def test_modules_import_no_torch():
    code = ("import sys, eor_envs.evaluation, eor_envs.leaderboard; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
