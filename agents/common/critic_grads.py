"""The critic loss of SAC-N / EDAC with the diversity term, differentiated by hand.

For a ReLU ensemble MLP the diversity term's double backward needs no autograd: with the masks
m_l = [z_l > 0] held fixed (their derivative is zero almost everywhere), the action gradient is a chain of
matmuls,
    v_L = m_L * w_out^T,   v_{l-1} = m_{l-1} * (v_l W_l^T),   G = grad_a Q = v_1 W_{1,a}^T,
where v_l = dQ/dz_l. The TD loss's gradient at layer l's pre-activations is then delta * v_l (delta =
dL_TD/dQ per sample), so the TD backward needs no input-gradient matmuls of its own, and both losses' weight
gradients share one matmul per layer:
    dL/dW_l = (delta * x_{l-1} + rho_{l-1})^T v_l,   rho_l = m_l * (rho_{l-1} W_l),   rho_0 = m_1 * (Gamma W_{1,a}),
with Gamma = eta * dES/dG (the diversity term's gradient at G, from autograd on the small [N, B, A] tensor).
Per 3-hidden-layer update that is 8 width x width matmuls instead of autograd's 12 (forward 2, action
gradients 2, TD backward 4, double backward 4), and no graph of [N, B, width] zero-filled ReLU gradients.
`SACConfig(manual_critic_grad=True)` uses it; the result equals autograd's to rounding (tests), but not bit
for bit, which is why it is opt-in (runs archived with the autograd path rerun exactly only on it).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from .networks import CriticEnsemble, EnsembleLinear


def _forward(critic: CriticEnsemble, obs: torch.Tensor, act: torch.Tensor):
    """(linear layers, xs, masks, q [N, B]) of a no-grad forward: xs[l] is the input of layer l, masks[l]
    where its output is positive (the ReLU's derivative, held fixed)."""
    lins = [m for m in critic.net if isinstance(m, EnsembleLinear)]
    if len(lins) != sum(isinstance(m, torch.nn.ReLU) for m in critic.net) + 1:
        raise ValueError("the hand-derived gradients need an ensemble MLP of Linear/ReLU pairs and a Linear head")
    n = critic.num_critics
    with torch.no_grad():
        x = torch.cat([obs.unsqueeze(0).expand(n, -1, -1), act.unsqueeze(0).expand(n, -1, -1)], dim=-1)
        xs, masks = [x], []
        for lin in lins[:-1]:
            z = torch.baddbmm(lin.bias, xs[-1], lin.weight)  # [N, B, H]
            masks.append(z > 0)
            xs.append(torch.relu(z))
        q = torch.baddbmm(lins[-1].bias, xs[-1], lins[-1].weight).squeeze(-1)  # [N, B]
    return lins, xs, masks, q


def critic_loss_backward(critic: CriticEnsemble, obs: torch.Tensor, act: torch.Tensor, target: torch.Tensor,
                         eta: float, diversity: Callable[[torch.Tensor], torch.Tensor]
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Sets `.grad` of every critic parameter to that of  sum_j mean_b (Q_j - y)^2 + eta * diversity(G)  and
    returns (q [N, B], td, div), all detached. obs [B, o], act [B, A], target [B]."""
    b, o = obs.shape
    lins, xs, masks, q = _forward(critic, obs, act)
    head = lins[-1]
    with torch.no_grad():
        vs = [masks[-1] * head.weight.transpose(1, 2)]  # dQ/dz of the last hidden layer, [N, B, H]
        for lin, m in zip(lins[len(masks) - 1:0:-1], masks[-2::-1], strict=True):
            vs.insert(0, m * torch.bmm(vs[0], lin.weight.transpose(1, 2)))
        w_act = lins[0].weight[:, o:, :]  # [N, A, H]: the first layer's action rows
        grads = torch.bmm(vs[0], w_act.transpose(1, 2))  # [N, B, A] = grad_a Q_j

    g = grads.detach().requires_grad_(True)
    with torch.enable_grad():
        div = diversity(g)
        gamma, = torch.autograd.grad(eta * div, g)  # [N, B, A]
    with torch.no_grad():
        err = q - target.unsqueeze(0)
        td = (err ** 2).mean(dim=1).sum()
        delta = (2.0 / b) * err.unsqueeze(-1)  # [N, B, 1] = dL_TD/dQ
        rho = masks[0] * torch.bmm(gamma, w_act)  # [N, B, H]: dL/d(the pre-mask v of layer 1)
        first_in = delta * xs[0]
        first_in[..., o:] += gamma  # the diversity term's gradient w.r.t. the first layer's action rows
        lins[0].weight.grad = torch.bmm(first_in.transpose(1, 2), vs[0])
        lins[0].bias.grad = (delta * vs[0]).sum(dim=1, keepdim=True)
        for l in range(1, len(lins) - 1):
            lin = lins[l]
            lin.weight.grad = torch.bmm((delta * xs[l] + rho).transpose(1, 2), vs[l])  # [N, H_in, H_out]
            lin.bias.grad = (delta * vs[l]).sum(dim=1, keepdim=True)
            rho = masks[l] * torch.bmm(rho, lin.weight)
        head.weight.grad = (torch.bmm(xs[-1].transpose(1, 2), delta) + rho.sum(dim=1).unsqueeze(-1))
        head.bias.grad = delta.sum(dim=1, keepdim=True)
    return q, td, div.detach()


def min_critic_action_grad(critic: CriticEnsemble, obs: torch.Tensor, act: torch.Tensor
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """(min_j Q_j(s, a) [B], its gradient w.r.t. a [B, A]) without autograd. Only the member that attains
    the minimum at a sample passes gradient back there (as autograd's backward of `min`), so each sample's
    input gradient is taken through that member alone: one member's worth of backward matmuls instead of N."""
    o = obs.shape[1]
    lins, _, masks, q = _forward(critic, obs, act)
    with torch.no_grad():
        q_min, j_min = q.min(dim=0)
        grad = torch.empty_like(act)
        # Samples grouped by their argmin member with one host sync (the group sizes), not one per member:
        # a stable sort keeps each group's rows ascending, as `nonzero` would give them.
        order = torch.argsort(j_min, stable=True)
        sizes = torch.bincount(j_min, minlength=critic.num_critics).tolist()
        for j, rows in enumerate(torch.split(order, sizes)):
            if not len(rows):
                continue
            v = masks[-1][j, rows] * lins[-1].weight[j, :, 0]  # [n_j, H] = dQ_j/dz of the last hidden layer
            for lin, m in zip(lins[len(masks) - 1:0:-1], masks[-2::-1], strict=True):
                v = m[j, rows] * (v @ lin.weight[j].T)
            grad[rows] = v @ lins[0].weight[j, o:, :].T
    return q_min, grad
