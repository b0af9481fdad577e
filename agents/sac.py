"""Soft actor-critic with an N-critic ensemble and the optional EDAC diversity term.

One module, several algorithms (the paper's table 8):
  * SAC             num_critics=2,  eta=0   (clipped double-Q)
  * SAC-N           num_critics=N,  eta=0
  * EDAC / RAVL     num_critics=N,  eta>0   (RAVL = this learner on model-based rollouts)

Critic target (the paper's Eq. 3, with SAC's entropy term):
    y = r + gamma (1 - done) [ min_j Q'_j(s', a') - alpha log pi(a'|s') ],   a' ~ pi(.|s')
A value-patch hook may replace the bracket for some transitions by a given value: a batch that
carries `patch_mask` (bool [B]) and `patch_value` (float [B]) uses
    y = r + gamma (1 - done) patch_value   where patch_mask
(SAC-OraclePatch patches the true value of the current policy at edge-of-reach next states).

Diversity term (An et al. 2021), at the buffer actions a:
    ES = 1/(N-1) E_{(s,a)} [ sum_{i != j} cos(grad_a Q_i(s,a), grad_a Q_j(s,a)) ]
added to the critic loss with weight eta. Actor: maximise min_j Q_j(s, a~pi) - alpha log pi.
Alpha is tuned to the target entropy (-act_dim by default), or fixed (`auto_alpha=False`).
Defaults follow the paper's table 6.

Departures from CORL's edac.py (which the paper's appendix D names as its base), the defaults because the
archived runs used them: one update runs critic -> actor -> alpha (SAC's usual order; CORL's EDAC runs alpha ->
actor -> critic, saying the reverse order "gives better results"), so the actor's loss sees this step's critic
and the target uses the alpha of the previous step; and only CORL's critic head init is kept (hidden biases
0.1 and near-zero actor heads are not). `update_order="alpha-first"` and `corl_init=True` give CORL's (one
policy sample serves the alpha and actor losses in either order, where CORL draws two). One gap remains under
`corl_init`: the critic's *first* layer keeps PyTorch's nn.Linear bound 1/sqrt(in) (in = obs + act dims), where
CORL's VectorizedLinear runs kaiming_uniform_ on each [in, out] weight, whose fan is `out`: 1/sqrt(hidden), 4x
narrower for Hopper (0.0625 vs 0.27; the later layers agree, hidden = hidden). Kept because the study's 15 archived
`corl` runs were made this way (docs/gridworld_study.md); matching it exactly means rerunning that group.

Seeding (kept for the archived runs): the policy-noise generator of seed s is seeded with s + 1, which is also
the global seed that initialises seed s + 1's networks, so the two streams are one Mersenne Twister's (drawn as
normals in one, uniform weights in the other). Seeds are therefore not independent in the strict sense; a fresh
scheme (`derive_seed(seed, "policy_noise")`) would change every run's numbers.
"""

from __future__ import annotations

import copy
import hashlib
import warnings
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from eor_envs.hardware import check_torch_device, warn_if_bf16_emulated
from eor_envs.rollout import check_count, check_number

from .common.checkpoint import refuse_config_changes
from .common.critic_grads import critic_loss_backward, min_critic_action_grad
from .common.networks import CriticEnsemble, TanhGaussianActor

UPDATE_ORDERS = ("critic-first", "alpha-first")


@dataclass(frozen=True)
class SACConfig:
    obs_dim: int
    act_dim: int
    num_critics: int = 2
    eta: float = 0.0
    hidden: int = 256
    layers: int = 3
    lr: float = 3e-4
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    target_entropy: float | None = None  # None -> -act_dim
    device: str = "cpu"
    init_alpha: float = 1.0
    auto_alpha: bool = True  # False: alpha stays at init_alpha (a fixed temperature, as in the first SAC)
    max_action: float = 1.0
    autocast_bf16: bool = False  # bf16 autocast of the forward passes (CPU or CUDA)
    # Gradients by hand (agents/common/critic_grads.py): with eta > 0 the critic loss's (8 instead of 12 width x
    # width matmuls), and the actor's through the min critic alone (1 member's backward instead of N). Equal to
    # autograd's to rounding, not bit for bit, so opt-in: the archived runs used autograd.
    manual_critic_grad: bool = False
    # CORL's EDAC (the paper's base, appendix D) where it differs: "alpha-first" runs alpha -> actor -> critic in
    # an update instead of SAC's critic -> actor -> alpha; corl_init sets hidden biases to 0.1 and the actor's
    # heads to U(-1e-3, 1e-3) (initial policy tanh(N(0, 1)) everywhere). The archived runs used the defaults.
    update_order: str = "critic-first"
    corl_init: bool = False

    def __post_init__(self):
        if self.update_order not in UPDATE_ORDERS:
            raise ValueError(f"update_order must be one of {UPDATE_ORDERS}, got {self.update_order!r}")
        for name in ("obs_dim", "act_dim", "num_critics", "hidden", "layers", "batch_size"):
            check_count(getattr(self, name), name)  # an int: 2.5 critics or True would reach torch as obscure errors
        check_number(self.eta, "eta", low=0)
        if self.eta > 0 and self.num_critics < 2:
            raise ValueError("the diversity term (eta > 0) needs num_critics >= 2")
        check_number(self.lr, "lr", low=0, open_low=True)
        check_number(self.gamma, "gamma", low=0, high=1, open_high=True)
        check_number(self.tau, "tau", low=0, high=1, open_low=True)
        check_number(self.init_alpha, "init_alpha", low=0, open_low=True)
        check_number(self.max_action, "max_action", low=0, open_low=True)
        if self.target_entropy is not None:
            check_number(self.target_entropy, "target_entropy")
        for name in ("auto_alpha", "autocast_bf16", "manual_critic_grad", "corl_init"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        check_torch_device(self.device)
        if self.manual_critic_grad and self.autocast_bf16:
            raise ValueError("manual_critic_grad computes in fp32: it cannot be combined with autocast_bf16")

    @property
    def entropy_target(self) -> float:
        return -float(self.act_dim) if self.target_entropy is None else float(self.target_entropy)


def corl_options(corl: bool) -> dict:
    """The SACConfig fields of CORL's EDAC details (a run's `corl` flag, tagged `_corl`), on or off."""
    return {"update_order": "alpha-first" if corl else "critic-first", "corl_init": bool(corl)}


def diversity_term(grads: torch.Tensor) -> torch.Tensor:
    """EDAC's ensemble similarity: grads [N, B, A] of each critic w.r.t. the action ->
    1/(N-1) * mean over B of sum_{i != j} cos(g_i, g_j)."""
    n = grads.shape[0]
    unit = grads / grads.norm(dim=-1, keepdim=True).clamp_min(1e-10)
    gram = torch.einsum("iba,jba->bij", unit, unit)  # [B, N, N] cosines
    off_diag = gram.sum(dim=(1, 2)) - gram.diagonal(dim1=1, dim2=2).sum(-1)
    return off_diag.mean() / (n - 1)


def critic_action_gradients(critic: nn.Module, obs: torch.Tensor, act: torch.Tensor,
                            create_graph: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """(q [N, B], grad_a Q_j [N, B, A]) at obs [B, o], act [B, A]: each member gets its own copy of the actions,
    so member j's gradient is its own (the diversity term trains through it with `create_graph`)."""
    a = act.unsqueeze(0).expand(critic.num_critics, -1, -1).clone().requires_grad_(True)
    q = critic(obs, a).float()
    grads, = torch.autograd.grad(q.sum(), a, create_graph=create_graph)
    return q, grads


class SAC:
    """SAC / SAC-N / EDAC learner. `update(batch) -> metrics`; `act(obs) -> actions`."""

    def __init__(self, config: SACConfig, seed: int = 0):
        self.config = c = config
        self.device = torch.device(c.device)
        if c.autocast_bf16:
            warn_if_bf16_emulated(self.device, "SACConfig(autocast_bf16=True)")
        torch.manual_seed(seed)  # network initialisation
        self.actor = TanhGaussianActor(c.obs_dim, c.act_dim, c.hidden, c.layers, c.max_action,
                                       corl_init=c.corl_init).to(self.device)
        self.critic = CriticEnsemble(c.obs_dim, c.act_dim, c.num_critics, c.hidden, c.layers,
                                     corl_init=c.corl_init).to(self.device)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(float(np.log(c.init_alpha)), device=self.device, requires_grad=True)
        # fused Adam: one kernel per step instead of ~10 small ops per parameter (the 3 x 64 grid-world
        # networks are overhead-bound: this and the two changes below took an update from 7.3 to ~5 ms).
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=c.lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=c.lr, fused=True)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.target_critic.parameters())
        # Private generator for policy noise, so results do not depend on other users of torch's RNG.
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed + 1)
        self.num_updates = 0

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp()

    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.config.autocast_bf16)

    # ------------------------------------------------------------------------------------ update
    def critic_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The Bellman target y [B] (Eq. 3 with the entropy term; patched where `patch_mask`)."""
        c = self.config
        with torch.no_grad(), self._autocast():
            next_act, next_logp = self.actor(batch["next_obs"], generator=self.generator)
            q_next = self.target_critic(batch["next_obs"], next_act).min(dim=0).values.float()
            v_next = q_next - self.alpha.detach() * next_logp.float()
            if "patch_mask" in batch:
                v_next = torch.where(batch["patch_mask"].bool(), batch["patch_value"].float(), v_next)
            return batch["rew"] + c.gamma * (1.0 - batch["done"]) * v_next

    def _critic_loss_autograd(self, batch, target) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sets the critic's gradients by autograd; (td, div, q [N, B])."""
        c = self.config
        with self._autocast():
            if c.eta > 0:
                q, grads = critic_action_gradients(self.critic, batch["obs"], batch["act"], create_graph=True)
                div = diversity_term(grads.float())
            else:
                q = self.critic(batch["obs"], batch["act"]).float()
                div = torch.zeros((), device=self.device)
            td = ((q - target.unsqueeze(0)) ** 2).mean(dim=1).sum()
            critic_loss = td + c.eta * div
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        return td, div, q

    def critic_step(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor,
                                                                    torch.Tensor]:
        """Critic: sum over members of the mean squared TD error, plus eta * diversity; (target, td, div, q [N, B])."""
        c = self.config
        target = self.critic_target(batch)
        if c.manual_critic_grad and c.eta > 0:
            self.critic_opt.zero_grad(set_to_none=True)
            q, td, div = critic_loss_backward(self.critic, batch["obs"], batch["act"], target, c.eta,
                                              diversity_term)
        else:
            td, div, q = self._critic_loss_autograd(batch, target)
        self.critic_opt.step()
        return target, td, div, q

    def policy_sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(a ~ pi(.|s) [B, A], log pi(a|s) [B]) with gradients: what the actor and alpha losses share."""
        with self._autocast():
            return self.actor(obs, generator=self.generator)

    def actor_step(self, obs: torch.Tensor, act_pi: torch.Tensor, logp: torch.Tensor) -> torch.Tensor:
        """Actor: maximise min_j Q_j(s, a) - alpha log pi(a|s) at a = act_pi. The critic is frozen for this
        pass, so the backward computes no critic weight gradients (they would be thrown away)."""
        c = self.config
        self.critic.requires_grad_(False)
        with self._autocast():
            if c.manual_critic_grad:  # the gradient through the min critic alone; same loss and gradient
                q_min, grad_a = min_critic_action_grad(self.critic, obs, act_pi.detach())
                actor_loss = (self.alpha.detach() * logp - q_min).mean()
                surrogate = (self.alpha.detach() * logp - (grad_a * act_pi).sum(-1)).mean()
            else:
                q_pi = self.critic(obs, act_pi).float()
                actor_loss = surrogate = (self.alpha.detach() * logp.float() - q_pi.min(dim=0).values).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        surrogate.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)
        return actor_loss

    def alpha_step(self, logp_d: torch.Tensor) -> torch.Tensor:
        """Temperature: drive the policy entropy towards the target (the loss is logged when alpha is fixed)."""
        c = self.config
        alpha_loss = -(self.log_alpha * (logp_d + c.entropy_target)).mean()
        if c.auto_alpha:
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
        return alpha_loss

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        c = self.config
        batch = {k: v.to(self.device) for k, v in batch.items()}
        if c.update_order == "alpha-first":  # CORL's EDAC: the actor sees the new alpha, the target the new actor
            act_pi, logp = self.policy_sample(batch["obs"])
            logp_d = logp.detach().float()
            alpha_loss = self.alpha_step(logp_d)
            actor_loss = self.actor_step(batch["obs"], act_pi, logp)
            target, td, div, q = self.critic_step(batch)
        else:  # SAC's order; the actor's loss sees this step's critic
            target, td, div, q = self.critic_step(batch)
            act_pi, logp = self.policy_sample(batch["obs"])
            logp_d = logp.detach().float()
            actor_loss = self.actor_step(batch["obs"], act_pi, logp)
            alpha_loss = self.alpha_step(logp_d)

        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, c.tau)
        self.num_updates += 1
        qd = q.detach()
        return {
            "critic_loss": float(td.detach()), "actor_loss": float(actor_loss.detach()),
            "alpha_loss": float(alpha_loss.detach()), "alpha": float(self.alpha.detach()),
            "q_mean": float(qd.mean()), "q_std": float(qd.std(dim=0).mean()) if c.num_critics > 1 else 0.0,
            "target_mean": float(target.mean()), "entropy": float(-logp_d.mean()),
            "diversity": float(div.detach()),
        }

    # ------------------------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions [n, act_dim] for observations [n, obs_dim] (a single [obs_dim] gives [act_dim])."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        o = torch.from_numpy(obs[None] if single else obs).to(self.device)
        a, _ = self.actor(o, deterministic=deterministic, need_log_prob=False, generator=self.generator)
        a = a.float().cpu().numpy()
        return a[0] if single else a

    @torch.no_grad()
    def sample_with_log_prob(self, obs: np.ndarray, generator: torch.Generator | None = None
                             ) -> tuple[np.ndarray, np.ndarray]:
        """(actions [n, act_dim] ~ pi(.|s), log pi(a|s) [n]) for observations [n, obs_dim]; the noise comes from
        `generator` if given (a diagnostic's own, leaving training's stream alone), else the agent's."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        a, logp = self.actor(o, generator=self.generator if generator is None else generator)
        return a.float().cpu().numpy(), logp.float().cpu().numpy()

    @torch.no_grad()
    def q_values(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """All critics' estimates [N, n] at (obs, act) (diagnostics)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        a = torch.as_tensor(np.asarray(act, dtype=np.float32), device=self.device)
        return self.critic(o, a).float().cpu().numpy()

    # ------------------------------------------------------------------------------------ state
    def policy_file(self, **meta) -> dict:
        """The deterministic policy alone as an 'eor-actor-v1' file (`TanhGaussianActor.policy_file`)."""
        return self.actor.policy_file(**meta)

    NETWORKS_KIND = "eor-sac-networks-v1"

    def networks_file(self, **meta) -> dict:
        """The actor, the critic ensemble and the temperature, without target, optimizers or RNG: what a probe
        of a finished run reads (`agents.gridworld_probe`), small enough to archive beside the policy file."""
        return {"kind": self.NETWORKS_KIND, "config": asdict(self.config), "actor": self.actor.state_dict(),
                "critic": self.critic.state_dict(), "log_alpha": self.log_alpha.detach().clone(), "meta": meta}

    @classmethod
    def from_networks_file(cls, state: dict, device: str = "cpu") -> SAC:
        """An agent for inspection (not for training on: its optimizers start fresh) from `networks_file`."""
        if not isinstance(state, dict) or state.get("kind") != cls.NETWORKS_KIND:
            kind = state.get("kind") if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"not an {cls.NETWORKS_KIND!r} file (found {kind!r})")
        agent = cls(SACConfig(**{**state["config"], "device": device}), seed=0)
        agent.actor.load_state_dict(state["actor"])
        agent.critic.load_state_dict(state["critic"])
        agent.target_critic.load_state_dict(state["critic"])
        with torch.no_grad():
            agent.log_alpha.copy_(state["log_alpha"])
        return agent

    @classmethod
    def from_state_dict(cls, state: dict, device: str = "cpu") -> SAC:
        """An agent restored from `state_dict()` (as a checkpoint holds it), built from the config it carries, for
        inspection: a generator state of another device type is reseeded without a warning."""
        agent = cls(SACConfig(**{**state["config"], "device": device}), seed=0)
        agent.load_state_dict(state, warn_generator=False)
        return agent

    def state_dict(self) -> dict:
        return {
            "config": asdict(self.config), "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(), "generator": self.generator.get_state(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict, warn_generator: bool = True) -> None:
        """`warn_generator`: warn when the policy-noise generator must be reseeded (a state saved on another
        device type); off for an agent loaded to be inspected (probes), which samples nothing to continue."""
        # Optimizers keep the loaded tensors themselves (no copy when dtype/device match): copy first so
        # that two agents never share Adam moments.
        refuse_config_changes("SAC config", state["config"], self.config, ignore=("device",))
        state = copy.deepcopy(state)
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_critic.load_state_dict(state["target_critic"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        gen = state["generator"]
        if gen.numel() == self.generator.get_state().numel():
            self.generator.set_state(gen)
        else:  # saved on another device type (CPU Mersenne-Twister vs CUDA Philox state): no exact
            # continuation exists; seed from the saved state so that loading stays deterministic, and say so.
            if warn_generator:
                warnings.warn(f"this state's policy-noise generator is another device type's ({gen.numel()} bytes, "
                              f"{self.device.type} needs {self.generator.get_state().numel()}): sampling continues "
                              "from a generator seeded from it, deterministically but not as the run would have gone "
                              "on where it was saved", stacklevel=2)
            digest = hashlib.sha256(gen.cpu().numpy().tobytes()).digest()
            self.generator.manual_seed(int.from_bytes(digest[:8], "little") >> 1)
        self.num_updates = int(state["num_updates"])
