"""The MeanFlow training target (Geng et al. 2025), in this package's time convention.

The paper puts data at time 0 and noise at 1 and writes u(z_t, r, t) with r < t. Here noise is at 0
and data at 1, and the network u(z, t, t_end) is the average velocity from the point z at time t
to time t_end >= t:  z_{t_end} = z_t + (t_end - t) u(z_t, t, t_end). Substituting paper time
1 - (ours) turns u into -u and d/dt into -d/dt, and the MeanFlow identity becomes

    u(z_t, t, t_end) = v(z_t, t) + (t_end - t) d/dt u(z_t, t, t_end),

the total derivative taken along the path, i.e. the jvp with tangent (v, 1, 0) on (z, t, t_end)
(the paper's tangent (v, 0, 1) on (z, r, t)).
"""

from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_flowpolicies.flows.paths import broadcast_time
from lerobot_flowpolicies.flows.reductions import per_sample_mean


def meanflow_target(
    average_velocity: Callable[..., Tensor],
    z: Tensor,
    t: Tensor,
    t_end: Tensor,
    v: Tensor,
    condition: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """The prediction u(z, t, t_end) (with its graph) and the stop-gradient target.

    The target is detached, so du/dt needs no graph; and where t_end = t it is v itself. The jvp therefore
    runs without a graph on the samples with t_end > t alone: a training step costs one forward and backward
    plus a graph-free jvp on that share of the batch (25% by the paper's default), not a jvp with graph
    on all of it. Every sample must be computed independently of the others (no batch statistics).

    Args:
        average_velocity: the network, (z (B, ...), t (B,), t_end (B,)[, condition (B, ...)]) -> (B, ...).
        z: (B, ...) points on the path at time t. t, t_end: (B,). v: (B, ...) the path velocity.
        condition: (B, ...) passed on to the network, sliced with the batch; None for an unconditional one.
    Returns:
        u: (B, ...), differentiable w.r.t. the network's parameters; u_target: (B, ...), detached.
    """
    context = () if condition is None else (condition,)
    u = average_velocity(z, t, t_end, *context)
    u_target = v.detach().clone()
    moving = t_end > t
    if bool(moving.any()):
        t_m, t_end_m, v_m = t[moving], t_end[moving], v[moving].detach()
        sub_context = tuple(c[moving].detach() for c in context)
        with torch.no_grad():
            _, du_dt = torch.func.jvp(
                lambda z_, t_, e_: average_velocity(z_, t_, e_, *sub_context),
                (z[moving].detach(), t_m, t_end_m),
                (v_m, torch.ones_like(t_m), torch.zeros_like(t_end_m)),
            )
        u_target[moving] = v_m + broadcast_time(t_end_m - t_m, v_m) * du_dt
    return u, u_target


def meanflow_loss(
    u: Tensor,
    u_target: Tensor,
    adaptive_weight_power: float = 0.0,
    eps: float = 1e-3,
    mask: Tensor | None = None,
) -> Tensor:
    """Squared error per sample (mean over its elements), optionally with MeanFlow's adaptive weight.

    With power p > 0 each sample's error e is weighted by stopgrad(1 / (e + eps)^p) (paper, Sec. 4.3);
    p = 0 is plain mean squared error. `mask` (broadcastable to u, 1 = keep) leaves out padded elements.
    """
    err = per_sample_mean((u - u_target).pow(2), mask)
    if adaptive_weight_power > 0:
        err = err / (err.detach() + eps).pow(adaptive_weight_power)
    return err.mean()
