"""Times for training: t for flow matching, (t, t_end) pairs for MeanFlow."""

import torch
from torch import Tensor

TIME_DISTRIBUTIONS = ("uniform", "logit_normal", "ddpm")


def sample_time(
    n: int,
    distribution: str = "uniform",
    *,
    device: torch.device | str | None = None,
    generator: torch.Generator | None = None,
    logit_normal_mean: float = 0.0,
    logit_normal_std: float = 1.0,
    alphas_cumprod: Tensor | None = None,
) -> Tensor:
    """(n,) times in [0, 1]: uniform, sigmoid of a normal (Esser et al. 2024; Geng et al. 2025), or "ddpm": the
    noise levels and weights of a DDPM's epsilon-prediction training (`ddpm_times`, from its `alphas_cumprod`)."""
    if distribution == "uniform":
        return torch.rand(n, device=device, generator=generator)
    if distribution == "logit_normal":
        z = torch.randn(n, device=device, generator=generator)
        return torch.sigmoid(logit_normal_mean + logit_normal_std * z)
    if distribution == "ddpm":
        if alphas_cumprod is None:
            raise ValueError("The ddpm time distribution needs the DDPM schedule's alphas_cumprod")
        times, weights = ddpm_times(alphas_cumprod)
        index = torch.multinomial(weights, n, replacement=True, generator=generator)
        return times[index].to(device)
    raise ValueError(f"Unknown time distribution {distribution!r}; choose one of {TIME_DISTRIBUTIONS}")


def ddpm_times(alphas_cumprod: Tensor) -> tuple[Tensor, Tensor]:
    """(T,) cumulative alphas of a DDPM schedule -> (times, weights), each (T,): the time on the linear path
    x_t = (1 - t) x0 + t x1 of each DDPM timestep's noise level, and the probability with which epsilon-prediction
    training on uniform timesteps weighs it, as a time of flow matching's velocity loss.

    DDPM's x_s = a x1 + b eps (a^2 = alphas_cumprod, a^2 + b^2 = 1) is x_t scaled by a + b, at t = a / (a + b).
    There the velocity is v = x1 - eps = (x_t - eps) / t, so an epsilon error is t times a velocity error and the
    uniform timesteps' epsilon loss is the velocity loss with weight t^2 at each of their times.
    """
    signal, noise = alphas_cumprod.sqrt(), (1 - alphas_cumprod).sqrt()
    times = signal / (signal + noise)
    return times, times**2 / (times**2).sum()


def sample_meanflow_times(
    n: int, equal_fraction: float, distribution: str = "uniform", **kwargs
) -> tuple[Tensor, Tensor]:
    """(t, t_end), each (n,), with t <= t_end; a fraction `equal_fraction` of them has t_end = t.

    Two independent draws are sorted (MeanFlow, Sec. 4); the samples with t_end = t train the
    instantaneous velocity, as plain flow matching does.
    """
    a = sample_time(n, distribution, **kwargs)
    b = sample_time(n, distribution, **kwargs)
    t, t_end = torch.minimum(a, b), torch.maximum(a, b)
    equal = torch.rand(n, device=t.device, generator=kwargs.get("generator")) < equal_fraction
    return t, torch.where(equal, t, t_end)
