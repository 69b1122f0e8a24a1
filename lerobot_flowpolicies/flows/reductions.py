"""Per-sample reductions of batched errors, shared by the losses."""

from torch import Tensor


def per_sample_mean(values: Tensor, mask: Tensor | None = None) -> Tensor:
    """(B, ...) -> (B,): each sample's mean over its elements; with `mask` (broadcastable to `values`, 1 = keep)
    over the kept elements only."""
    if mask is None:
        return values.flatten(1).mean(dim=1)
    mask = mask.expand_as(values)
    return (values * mask).flatten(1).sum(dim=1) / mask.flatten(1).sum(dim=1).clamp_min(1)
