"""ODE samplers from noise (t = 0) to data (t = 1). Each makes exactly `num_steps` network calls."""

from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_flowpolicies.flows.paths import broadcast_time

VelocityFn = Callable[[Tensor, Tensor], Tensor]
"""(x_t: (B, ...), t: (B,)) -> velocity (B, ...)."""
AverageVelocityFn = Callable[[Tensor, Tensor, Tensor], Tensor]
"""(z_t: (B, ...), t: (B,), t_end: (B,)) -> average velocity over [t, t_end], (B, ...)."""


def _time_grid(num_steps: int, like: Tensor, t_start: float | Tensor = 0.0) -> Tensor:
    """(num_steps + 1, B) times, for each of `like`'s B samples from its start time to 1 in equal steps;
    `t_start` is one start time for all or (B,) start times."""
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    in_range = (t_start >= 0) & (t_start < 1)
    if not (bool(in_range.all()) if isinstance(t_start, Tensor) else in_range):
        raise ValueError(f"t_start must be in [0, 1), got {t_start}")
    start = torch.as_tensor(t_start, device=like.device, dtype=like.dtype).expand(like.shape[0])
    fraction = torch.linspace(0.0, 1.0, num_steps + 1, device=like.device, dtype=like.dtype)
    return start + (1 - start) * fraction[:, None]


def euler(
    velocity: VelocityFn,
    x0: Tensor,
    num_steps: int,
    return_trajectory: bool = False,
    t_start: float | Tensor = 0.0,
) -> Tensor:
    """Euler integration of dx/dt = velocity(x, t) from t = `t_start` (where the state is x0; a float, or (B,)
    per-sample start times) to 1 in `num_steps` equal steps.

    Returns x1 (B, ...), or the whole trajectory (num_steps + 1, B, ...) if `return_trajectory`.
    """
    grid = _time_grid(num_steps, x0, t_start)
    x, path = x0, [x0]
    for t, t_next in zip(grid[:-1], grid[1:], strict=True):
        x = x + broadcast_time(t_next - t, x) * velocity(x, t)
        path.append(x)
    return torch.stack(path) if return_trajectory else x


def meanflow_sample(
    average_velocity: AverageVelocityFn,
    x0: Tensor,
    num_steps: int = 1,
    return_trajectory: bool = False,
    t_start: float | Tensor = 0.0,
) -> Tensor:
    """MeanFlow sampling: z_{t_end} = z_t + (t_end - t) u(z_t, t, t_end) over `num_steps` equal intervals from
    t = `t_start` (a float, or (B,) per-sample start times) to 1.

    One step from t = 0 is the paper's Algorithm 2 (`x = e - u(e, 0, 1)` there, with time reversed).
    """
    grid = _time_grid(num_steps, x0, t_start)
    x, path = x0, [x0]
    for t, t_next in zip(grid[:-1], grid[1:], strict=True):
        x = x + broadcast_time(t_next - t, x) * average_velocity(x, t, t_next)
        path.append(x)
    return torch.stack(path) if return_trajectory else x
