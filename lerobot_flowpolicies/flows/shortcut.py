"""Shortcut models (Frans et al. 2025), in this package's time convention (noise at 0, data at 1).

The network u(z, t, t_end) is told where its step ends: z_{t_end} = z_t + (t_end - t) u(z_t, t, t_end), the
average velocity of MeanFlow's network. Flow matching trains the empty step u(z_t, t, t), the instantaneous
velocity. Self-consistency trains a step of size d as the mean of two steps of size d / 2,

    u(z_t, t, t + d) = (u(z_t, t, t + d/2) + u(z', t + d/2, t + d)) / 2,   z' = z_t + (d/2) u(z_t, t, t + d/2),

with the right-hand side as a target without gradient: no teacher and no jvp. Step sizes are powers of two
from 1 down to 2 / max_steps, each on its own grid of start times; the two half steps of the smallest size
are empty-step (flow-matching) calls, as in the reference code, where the smallest step is the flow one.
Unlike the reference code, the path is the plain linear one (no 1e-5 floor on the noise at t = 1) and
neither the midpoint nor the target is clipped to [-4, 4].
"""

import math
from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_flowpolicies.flows.paths import broadcast_time


def sample_shortcut_steps(
    n: int, max_steps: int, *, device: torch.device | str | None = None, generator: torch.Generator | None = None
) -> tuple[Tensor, Tensor]:
    """(t, d), each (n,): step sizes d = 2^-k, the levels k = 0 .. log2(max_steps) - 1 in turn along the
    batch from a random first one (the reference code's equal shares, and every level in turn when n is
    smaller than their number), and t uniform on d's grid {0, d, ..., 1 - d}."""
    if max_steps < 2 or max_steps & (max_steps - 1):
        raise ValueError(f"max_steps must be a power of two >= 2, got {max_steps}")
    n_levels = int(math.log2(max_steps))
    first = torch.randint(n_levels, (1,), generator=generator).to(device)
    levels = (torch.arange(n, device=device) + first) % n_levels
    d = 2.0 ** -levels.float()
    t = torch.floor(torch.rand(n, device=device, generator=generator) / d) * d
    return t, d


def shortcut_target(
    average_velocity: Callable[..., Tensor],
    z: Tensor,
    t: Tensor,
    d: Tensor,
    max_steps: int,
    condition: Tensor | None = None,
) -> Tensor:
    """The self-consistency target for u(z, t, t + d): the mean of two half steps, without gradient.

    Args:
        average_velocity: the network, (z (B, ...), t (B,), t_end (B,)[, condition (B, ...)]) -> (B, ...).
        z: (B, ...) points on the path at time t. t, d: (B,) start times and step sizes, d >= 2 / max_steps.
        max_steps: the finest grid: half steps of size 1 / max_steps are told as empty steps (t_end = t).
        condition: (B, ...) passed on to the network; None for an unconditional one.
    Returns:
        (B, ...) detached target.
    """
    context = () if condition is None else (condition.detach(),)
    half = d / 2
    empty = half <= 1 / max_steps
    with torch.no_grad():
        u_first = average_velocity(z, t, torch.where(empty, t, t + half), *context)
        z_mid = z + broadcast_time(half, z) * u_first
        u_second = average_velocity(z_mid, t + half, torch.where(empty, t + half, t + d), *context)
    return (u_first + u_second) / 2
