"""Times for training: t for flow matching, (t, t_end) pairs for MeanFlow."""

import torch
from torch import Tensor

TIME_DISTRIBUTIONS = ("uniform", "logit_normal")


def sample_time(
    n: int,
    distribution: str = "uniform",
    *,
    device: torch.device | str | None = None,
    generator: torch.Generator | None = None,
    logit_normal_mean: float = 0.0,
    logit_normal_std: float = 1.0,
) -> Tensor:
    """(n,) times in [0, 1]: uniform, or sigmoid of a normal (Esser et al. 2024; Geng et al. 2025)."""
    if distribution == "uniform":
        return torch.rand(n, device=device, generator=generator)
    if distribution == "logit_normal":
        z = torch.randn(n, device=device, generator=generator)
        return torch.sigmoid(logit_normal_mean + logit_normal_std * z)
    raise ValueError(f"Unknown time distribution {distribution!r}; choose one of {TIME_DISTRIBUTIONS}")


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
