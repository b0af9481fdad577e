"""The policy forms `eor evaluate` and `evaluate()` accept, each turned into `obs [n, obs_dim] -> actions
[n, act_dim]` (`as_policy`): a "module:attr" string, a path to an eor agent checkpoint, a `torch.nn.Module`, an
object with `act` or a Stable-Baselines3 style `predict`, or a plain callable; and the check of what a policy
returns (`checked_actions`), which also turns an exception raised in the user's code into a `PolicyError` that
names it and the line that raised it.

This module imports no torch: torch is loaded only to read an eor agent checkpoint, and a module is recognised
as one only when the caller has imported torch already.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]  # obs [n, obs_dim] -> actions [n, act_dim]
TORCH_MAGIC = (b"PK\x03\x04", b"\x80")  # torch.save's zip archive; its legacy format, a pickle


class PolicyError(ValueError):
    """The user's policy raised while it was called (or its module while it was imported): the message names
    the exception and the line of the user's code that raised it; `__cause__` is the exception itself."""


class ObservationMismatch(ValueError):
    """An eor checkpoint's policy was given observations of another size: eor's own check, reported as it is
    (not as an error the user's code raised)."""


def _raised(err: BaseException) -> str:
    """'KeyError: 'scale' (my_agent.py, line 7, in act)': the exception and the innermost frame of the user's code,
    not of an installed library's (torch's F.linear raising on a bad input names the user's forward, not torch)."""
    frames = traceback.extract_tb(err.__traceback__)
    libraries = (f"{os.sep}site-packages{os.sep}", f"{os.sep}dist-packages{os.sep}", str(Path(__file__).parent))
    frames = [f for f in frames if not any(lib in f.filename for lib in libraries)] or frames
    where = f" ({Path(frames[-1].filename).name}, line {frames[-1].lineno}, in {frames[-1].name})" if frames else ""
    if isinstance(err, SyntaxError) and err.filename:  # the frame is importlib's; the error's own place is the file's
        where = f" ({Path(err.filename).name}, line {err.lineno})"
    return f"{type(err).__name__}: {err}{where}"


def _sac_state(obj):
    """The SAC state inside a checkpoint: SAC.state_dict(), an MBPO/online checkpoint holding one under
    'agent', or an 'eor-actor-v1' policy file. Returns (config kwargs, actor weights) or None."""
    if not isinstance(obj, dict):
        return None
    if obj.get("format") == "eor-actor-v1":
        return {k: obj[k] for k in ("obs_dim", "act_dim", "hidden", "layers", "max_action")}, obj["actor"]
    if isinstance(obj.get("config"), dict) and "actor" in obj and "critic" in obj:
        return obj["config"], obj["actor"]
    for key in ("agent", "mbpo", "sac"):
        found = _sac_state(obj.get(key))
        if found is not None:
            return found
    return None


def load_agent_checkpoint(path: str | os.PathLike) -> Policy:
    """A saved eor agent (agents.sac.SAC) as its deterministic policy. Imports torch.

    The file is unpickled (torch.load): load only checkpoints you trust. Submissions never are.
    """
    try:
        from dataclasses import fields

        from agents.common.checkpoint import load_checkpoint
        from agents.sac import SAC, SACConfig
    except ImportError as err:
        raise ValueError(f"eor agent checkpoints are not supported without the agents package ({err})") from err
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(TORCH_MAGIC):  # not a torch file at all: not "damaged", and maybe meant as code
        if str(path).endswith(".py"):
            raise ValueError(f"{path} is a Python file, not a checkpoint: give a policy in your own code as "
                             f"'module:attr' (e.g. '{Path(path).stem}:policy', from the module's folder)")
        raise ValueError(f"{path} is not a torch checkpoint (eor's policy.pt or checkpoint.pt); the policy forms "
                         "are 'module:attr', an eor checkpoint file, or a Python object")
    try:
        obj = load_checkpoint(path, resume_hint=False)  # `eor evaluate` has no --no-resume to suggest
    except Exception as err:  # torch raises many kinds of errors on a file that is not a checkpoint
        raise ValueError(f"cannot load {path} as an eor checkpoint: {err}") from err
    try:
        found = _sac_state(obj)
    except KeyError as err:
        raise ValueError(f"{path} is not a usable eor checkpoint: its eor-actor-v1 record lacks {err}") from err
    if found is None:
        keys = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
        raise ValueError(f"{path} holds no eor SAC agent (a SAC state_dict, an MBPO checkpoint or an "
                         f"eor-actor-v1 policy file); found {keys}")
    config, actor = found
    known = {f.name for f in fields(SACConfig)}
    try:  # the right keys with the wrong contents: a damaged file, or one of another program's
        sac = SAC(SACConfig(**{**{k: v for k, v in dict(config).items() if k in known}, "device": "cpu"}), seed=0)
        sac.actor.load_state_dict(actor)
    except (TypeError, KeyError, RuntimeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{path} is not a usable eor checkpoint: its agent config or actor weights do not fit "
                         f"({type(err).__name__}: {first})") from err
    sac.actor.eval()
    obs_dim, trained_on = sac.config.obs_dim, obj.get("gym_id") if isinstance(obj, dict) else None

    def policy(obs):
        if np.ndim(obs) != 2 or np.shape(obs)[1] != obs_dim:  # else torch's "mat1 and mat2 shapes cannot be..."
            raise ObservationMismatch(f"{path} is a policy for observations of size {obs_dim}"
                             f"{f' (it was trained on {trained_on})' if trained_on else ''}; this env's observations "
                             f"have shape {np.shape(obs)[1:]}")
        return sac.act(obs, deterministic=True)

    policy.trained_on = trained_on  # what evaluate() compares with the env it is asked for (`warn_if_other_env`)
    return policy


def warn_if_other_env(policy, env_id: str) -> None:
    """Warn when an eor checkpoint records another real env than `env_id`: Walker2d-v5's and HalfCheetah-v5's
    observations and actions have the same sizes, so nothing else would notice. A grid-world rollout env's
    policy is evaluated on eor/GridWorld-v0, which is no other env."""
    trained_on = getattr(policy, "trained_on", None)
    if not isinstance(trained_on, str):
        return
    real = "eor/GridWorld-v0" if trained_on.startswith("eor/GridWorld") else trained_on
    if real != env_id:
        import warnings

        warnings.warn(f"this policy was trained on {trained_on}, and is evaluated on {env_id}", stacklevel=3)


def as_policy(policy) -> Policy:
    """Turn any supported policy form into `obs[n, d] -> act[n, a]`.

    Forms, tried in this order: a "module:attr" string (resolved, then treated as below) or a path to
    an eor checkpoint file; an object with `act(obs)` (eor agents); an object with a Stable-Baselines3
    style `predict(obs, deterministic=True) -> (actions, state)`, a torch module included (SB3's own
    `model.policy` is one: its `forward` samples, its `predict` is the documented deterministic form); any
    other torch module, called on a tensor; a plain callable. A class is refused: its instance is the policy.
    """
    if isinstance(policy, (str, os.PathLike)):
        text = os.fspath(policy)
        if os.path.isfile(text):
            return load_agent_checkpoint(text)
        return as_policy(resolve_attr(text))
    if isinstance(policy, type):  # `--policy my_agent:Actor`: calling the class would build an Actor, not act
        raise ValueError(f"{policy.__qualname__} is a class, not a policy: give an instance (in your module, e.g. "
                         f"`policy = {policy.__qualname__}(...)`, then 'module:policy')")
    if _is_torch_module(policy):
        return _module_policy(policy)
    if callable(getattr(policy, "act", None)):
        return lambda obs: policy.act(obs)
    if _sb3_predict(policy):
        return lambda obs: policy.predict(obs, deterministic=True)[0]
    if callable(policy):
        return policy
    raise ValueError(f"not a policy: {type(policy).__name__} (need a callable, .act(obs), "
                     f".predict(obs, deterministic=True), 'module:attr' or a checkpoint path)")


def _is_torch_module(obj) -> bool:
    torch = sys.modules.get("torch")  # a torch module exists only if torch was imported: never import it here
    return (torch is not None and isinstance(obj, torch.nn.Module)
            and not callable(getattr(obj, "act", None)) and not _sb3_predict(obj))


def _sb3_predict(obj) -> bool:
    """Whether `obj.predict` is Stable-Baselines3's form, `predict(obs, deterministic=...)`: a module's own
    `predict(x)` (a user's helper) is not, and such a module is called as a module."""
    predict = getattr(obj, "predict", None)
    if not callable(predict):
        return False
    try:
        params = inspect.signature(predict).parameters
    except (TypeError, ValueError):  # a builtin without a signature: take it at its word
        return True
    return "deterministic" in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def _module_policy(net) -> Policy:
    """A torch module `net(obs tensor) -> action tensor` as a policy: observations go in as a tensor of its
    parameters' dtype and device, without gradients."""
    import torch

    first = next(iter(net.parameters()), None)
    dtype, device = (torch.float32, "cpu") if first is None else (first.dtype, first.device)

    def policy(obs):
        with torch.no_grad():
            return net(torch.as_tensor(np.asarray(obs), dtype=dtype, device=device))

    return policy


def resolve_attr(spec: str):
    """'package.module:attr.sub' -> the object (the module is imported)."""
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"policy must be 'module:attr' or an existing checkpoint file, got {spec!r}")
    if module.startswith("."):  # importlib would raise a TypeError of its own, reported as the module's
        raise ValueError(f"policy {spec!r}: a relative module name cannot be imported here; give the module's "
                         "absolute name (the folder holding it on PYTHONPATH or the working directory)")
    try:
        obj = importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"cannot import module {module!r} of policy {spec!r}: {err}") from err
    except Exception as err:  # a SyntaxError, or anything the module's own top-level code raises
        raise PolicyError(f"cannot import module {module!r} of policy {spec!r}: it raised {_raised(err)}") from err
    for name in attr.split("."):
        if not hasattr(obj, name):
            raise ValueError(f"module {module!r} has no attribute {attr!r} (policy {spec!r})")
        obj = getattr(obj, name)
    return obj


def checked_actions(policy: Policy, obs: np.ndarray, act_dim: int) -> np.ndarray:
    """`policy(obs)` as float64 actions [n, act_dim], finite; else ValueError saying what the policy returned,
    or PolicyError naming what it raised (an error in the user's code is theirs to read, not eor's)."""
    try:
        a = policy(obs)
    except ObservationMismatch:
        raise
    except Exception as err:
        raise PolicyError(f"the policy raised {_raised(err)} when called with observations of shape {obs.shape} "
                          f"({obs.dtype})") from err
    returned = type(a).__name__  # (named as returned: a tensor is converted below)
    if hasattr(a, "detach"):  # a torch tensor returned by a plain callable
        a = a.detach().cpu()
        if a.is_floating_point():  # bfloat16 has no NumPy dtype; float64 holds every float dtype exactly
            a = a.double()
        a = a.numpy()
    if a is None:  # np.asarray(None, float64) is a NaN scalar: "shape ()" would hide a missing `return`
        raise ValueError(f"policy returned None, not an array of actions [n, {act_dim}] (a missing `return`?)")
    try:
        raw = np.asarray(a)
        # Real numbers only, as the envs take them: True as 1.0, a complex's dropped imaginary part, "0.5" (also
        # inside an object array, which astype would parse) are not actions.
        if raw.dtype.kind not in "iuf":
            raise TypeError(f"its dtype is {raw.dtype}; actions are real numbers")
        a = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError) as err:  # a dict, strings, ragged lists, bools, complex numbers, objects
        raise ValueError(f"policy returned {returned}, not an array of actions [n, {act_dim}] ({err})") from err
    if a.shape != (len(obs), act_dim):
        raise ValueError(f"policy returned actions of shape {a.shape} for observations of shape {obs.shape}; "
                         f"expected {(len(obs), act_dim)}")
    if not np.isfinite(a).all():
        raise ValueError("policy returned non-finite actions (NaN or inf)")
    return a
