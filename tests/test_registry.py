"""Tests parametrised over every registered eor id (Gymnasium's own style): check_env, same-seed
determinism, pickling, and single-env vs vector-env equality."""

from __future__ import annotations

import pickle
import tempfile
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import eor_envs
from eor_envs.learned.testing import registry_make_kwargs

# Extra constructor arguments for ids that cannot be built bare (e.g. a dataset to start from).
# Families register their needs here; a test fixture may build what they point at.
MAKE_KWARGS: dict[str, dict] = {}
# Learned-model ids need a model file and start states: an untrained model on healthy states will do.
MAKE_KWARGS.update(registry_make_kwargs(tempfile.mkdtemp(prefix="eor-registry-")))

IDS = eor_envs.registered_ids()


def make(env_id, **kw):
    return gym.make(env_id, **{**MAKE_KWARGS.get(env_id, {}), **kw})


def make_vec(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, **{**MAKE_KWARGS.get(env_id, {}), **kw})


def rollout(env, seed, steps=12, action_seed=0):
    """Reset with `seed`, then step with actions drawn from `action_seed` (fixed by default, so two
    rollouts differ only where the env's own seeding makes them differ)."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(action_seed)
    out = [obs]
    for _ in range(steps):
        obs, rew, term, trunc, _ = env.step(env.action_space.sample())
        out += [obs, rew, term, trunc]
        if np.all(np.logical_or(term, trunc)):
            obs, _ = env.reset()
            out.append(obs)
    return out


def same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_registry_lists_the_grid_world():
    assert {"eor/GridWorld-v0", "eor/GridWorldRollout-v0"} <= set(IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity")
        check_env(env.unwrapped, skip_render_check=env.render_mode is None)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    assert same(rollout(make(env_id), 7), rollout(make(env_id), 7))
    a, b = rollout(make(env_id), 7), rollout(make(env_id), 8)  # same actions: only the env's seed differs
    assert not np.array_equal(a[0], b[0]) and not same(a, b)


@pytest.mark.parametrize("env_id", IDS)
def test_pickle_roundtrip_mid_episode(env_id):
    env = make(env_id)
    env.reset(seed=3)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    a = env.action_space.sample()
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = clone.step(a)
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2
    # the env's RNG travels with it: an unseeded reset draws the same start in both
    np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])


@pytest.mark.parametrize("env_id", IDS)
def test_vector_env_is_native_and_matches_single_envs(env_id):
    n = 4
    vec = make_vec(env_id, n)
    assert not isinstance(vec, gym.vector.SyncVectorEnv | gym.vector.AsyncVectorEnv), "expected a native vector env"
    obs, _ = vec.reset(seed=11)
    singles = [make(env_id) for _ in range(n)]
    starts = getattr(vec.unwrapped, "states", obs)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=0, options=_start_options(env_id, starts[i]))
        np.testing.assert_allclose(o, obs[i], rtol=0, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(3):
        act = rng.uniform(-1, 1, size=vec.action_space.shape).astype(np.float32)
        vo, vr, vt, vtr, _ = vec.step(act)
        for i, env in enumerate(singles):
            o, r, t, tr, _ = env.step(act[i])
            np.testing.assert_allclose(o, vo[i], rtol=0, atol=1e-9)
            assert abs(r - vr[i]) <= 1e-9 and t == vt[i] and tr == vtr[i]


def _start_options(env_id, state):
    """Reset options that put a single env at a given full state (each family's documented key)."""
    if "Oracle" in env_id:
        env = gym.make(env_id).unwrapped
        nq = env.vector_env.dynamics.task.nq
        return {"qpos": state[:nq], "qvel": state[nq:]}
    return {"states": state}


@pytest.mark.parametrize("env_id", IDS)
def test_vector_infos_carry_gymnasium_key_masks(env_id):
    """Every info key of a native vector env has its boolean `_key` mask, as sync vector envs give."""
    vec = make_vec(env_id, 3)
    _, info = vec.reset(seed=0)
    steps = [vec.step(vec.action_space.sample())[4] for _ in range(2)]
    for inf in (info, *steps):
        keys = [k for k in inf if not k.startswith("_")]
        assert sorted(k for k in inf if k.startswith("_")) == sorted(f"_{k}" for k in keys)
        for k in keys:
            assert inf[f"_{k}"].dtype == bool and inf[f"_{k}"].shape == (3,)
    single_info = make(env_id).reset(seed=0)[1]
    assert not any(k.startswith("_") for k in single_info)


@pytest.mark.parametrize("env_id", IDS)
def test_native_vector_envs_refuse_per_env_seed_lists(env_id):
    vec = make_vec(env_id, 2)
    with pytest.raises(ValueError, match="one int seed"):
        vec.reset(seed=[1, 2])


@pytest.mark.parametrize("env_id", IDS)
def test_single_env_np_random_is_the_one_episodes_draw_from(env_id):
    env = make(env_id).unwrapped
    starts = []
    for _ in range(2):
        env.np_random = np.random.default_rng(5)
        starts.append(env.reset()[0])
    np.testing.assert_array_equal(*starts)
    assert env.np_random_seed == -1  # a generator set, not seeded: Gymnasium's convention
    fresh = make(env_id).unwrapped  # the seed it reports is the one its episodes draw from (Gymnasium's check)
    first = fresh.reset()[0]
    np.testing.assert_array_equal(fresh.reset(seed=fresh.np_random_seed)[0], first)
    assert fresh.reset(seed=3) and fresh.np_random_seed == 3
    vec = make_vec(env_id, 2)  # the vector form's too: the seed of the generator its first reset drew from
    first = vec.reset()[0]
    np.testing.assert_array_equal(vec.reset(seed=vec.np_random_seed)[0], first)


@pytest.mark.parametrize("env_id", [i for i in IDS if "Rollout" in i or "Oracle" in i or "Model" in i])
def test_rollout_envs_refuse_a_render_mode(env_id):
    with pytest.raises(ValueError, match="do not render"):
        make(env_id, render_mode="rgb_array")
    with pytest.raises(ValueError, match="do not render"):  # the vector form too (not a TypeError)
        make_vec(env_id, 2, vectorization_mode="vector_entry_point", render_mode="rgb_array")


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("dtype", [np.bool_, np.str_, np.complex128])
def test_non_real_actions_are_refused_by_name(env_id, dtype):
    """NumPy's casts would read bools as 0/1, numeric strings as numbers and drop imaginary parts: an
    agent's bug that becomes a quiet wrong trajectory. Single and vector envs name the dtype instead."""
    env, vec = make(env_id), make_vec(env_id, 2)
    env.reset(seed=0)
    vec.reset(seed=0)
    shape = env.action_space.shape
    with pytest.raises(ValueError, match="actions must be real numbers, got dtype"):
        env.step(np.ones(shape).astype(dtype))
    with pytest.raises(ValueError, match="actions must be real numbers"):
        vec.step(np.ones((2, *shape)).astype(dtype))
    vec.step(np.zeros((2, *shape), dtype=np.float32))  # the refused step changed nothing


TASK_IDS = [i for i in IDS if "task" in gym.spec(i).kwargs]


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_the_id_fixes_the_task(env_id):
    """`task` is a registered keyword (spec.kwargs says which task an id is), but the id names the task: passing
    another one would give, say, a Walker2d env under the Hopper id, so it is refused in both forms."""
    task = gym.spec(env_id).kwargs["task"]
    other = next(t for t in ("hopper", "walker2d") if t != task)
    for build in (lambda **kw: make(env_id, **kw), lambda **kw: make_vec(env_id, 2, vectorization_mode=
                                                                            "vector_entry_point", **kw)):
        with pytest.raises(ValueError, match=f"{env_id} is the {task} task; task='{other}' cannot change it"):
            build(task=other)
        env = build(task=task)  # its own task, as the registry passes it, is accepted
        assert env.spec.id == env_id and env.action_space.shape[-1] == (3 if task == "hopper" else 6)
        env.close()
    assert len(TASK_IDS) == 6  # {Hopper, HalfCheetah, Walker2d} x {Oracle, Model}


@pytest.mark.parametrize("env_id", IDS)
def test_a_single_envs_errors_give_its_own_shapes(env_id):
    """The single form steps a vector env of one, but its errors name what the user gave: an action's index, not
    (0, i) of the batch, and a start state's shape, not [1, d]."""
    env = make(env_id)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape)
    action[-1] = np.nan
    with pytest.raises(ValueError, match=rf"actions must be finite; got nan at index {len(action) - 1}$"):
        env.step(action)
    task = gym.spec(env_id).kwargs.get("task")
    if env_id.startswith("eor/GridWorld"):
        bad, match = {"states": np.zeros(3)}, r"states\"?\]? must have shape [\[(]2,?[\])], got \(3,\)$"
    elif "Oracle" in env_id:
        from eor_envs.mujoco.tasks import get_task

        nq, nv = get_task(task).nq, get_task(task).nv
        bad = {"qpos": np.zeros(nq - 1), "qvel": np.zeros(nv)}
        match = rf"qpos must have shape \[{nq}\].*got \({nq - 1},\)$"
    else:
        dim = env.observation_space.shape[0]
        bad, match = {"observations": np.zeros(dim + 1)}, rf"must have shape \[{dim}\], got \({dim + 1},\)$"
    with pytest.raises(ValueError, match=match):
        env.reset(options=bad)
    env.close()
