"""Consistency distillation of a flow teacher, in the local form of consistency trajectory models (CTM, Kim et al.
2024) that Consistency Policy (Prasad et al. 2024) uses, in this package's time convention (noise at 0, data at 1).

The student is told where its step ends, z_{t_end} = z_t + (t_end - t) u(z_t, t, t_end) (MeanFlow's and the
shortcut model's network). Its jump from t to t_end is trained to land where the teacher's ODE goes for a short
step, from t to u = min(t + teacher_step, t_end), followed by the student's own jump from u to t_end:

    u(z_t, t, t_end) = ((u - t) v_teacher(z_t, t) + (t_end - u) u(z_u, u, t_end)) / (t_end - t),
    z_u = z_t + (u - t) v_teacher(z_t, t),

with the right-hand side as a target without gradient. This is the shortcut model's self-consistency with its
first half step replaced by one Euler step of the teacher: an interval shorter than `teacher_step` is the
teacher's velocity alone, and longer ones are built from it. Errors are compared as average velocities (the
jump divided by its length) with the pseudo-Huber distance of improved consistency training (Song and Dhariwal
2024), on each sample's mean squared error. Unlike CTM, the two endpoints are not both carried on to t = 1
before they are compared, which would cost two more network calls per sample.
"""

from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_flowpolicies.flows.paths import broadcast_time


def sample_consistency_times(
    n: int, *, device: torch.device | str | None = None, generator: torch.Generator | None = None
) -> tuple[Tensor, Tensor]:
    """(t, t_end), each (n,): t uniform on [0, 1), t_end uniform on [t, 1]."""
    t = torch.rand(n, generator=generator).to(device)
    t_end = t + (1 - t) * torch.rand(n, generator=generator).to(device)
    return t, t_end


def consistency_target(
    teacher_velocity: Callable[[Tensor, Tensor], Tensor],
    average_velocity: Callable[[Tensor, Tensor, Tensor], Tensor],
    z: Tensor,
    t: Tensor,
    t_end: Tensor,
    teacher_step: float,
) -> Tensor:
    """The consistency-distillation target for u(z, t, t_end), without gradient.

    Args:
        teacher_velocity: the frozen teacher, (z (B, ...), t (B,)) -> velocity (B, ...).
        average_velocity: the student, (z (B, ...), t (B,), t_end (B,)) -> average velocity (B, ...).
        z: (B, ...) points on the path at time t. t, t_end: (B,) with t <= t_end.
        teacher_step: the length of the teacher's Euler step, > 0.
    Returns:
        (B, ...) detached target.
    """
    with torch.no_grad():
        u = torch.minimum(t + teacher_step, t_end)
        v = teacher_velocity(z, t)
        z_u = z + broadcast_time(u - t, z) * v
        rest = average_velocity(z_u, u, t_end)
        jump = broadcast_time(u - t, z) * v + broadcast_time(t_end - u, z) * rest
        length = t_end - t
        return torch.where(broadcast_time(length > 0, z), jump / broadcast_time(length.clamp_min(1e-12), z), v)


def pseudo_huber(mean_squared: Tensor, c: float) -> Tensor:
    """sqrt(m + c^2) - c of per-sample mean squared errors m (B,): about m / (2c) below c^2, sqrt(m) above."""
    return (mean_squared + c**2).sqrt() - c
