"""The straight (rectified-flow) probability path between noise x0 and data x1."""

from torch import Tensor


def broadcast_time(t: Tensor, like: Tensor) -> Tensor:
    """(B,) times -> (B, 1, ..., 1) so that they broadcast against `like` of shape (B, ...)."""
    return t.reshape(-1, *([1] * (like.ndim - 1)))


def linear_path(x0: Tensor, x1: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
    """x_t = (1 - t) x0 + t x1 and its velocity x1 - x0.

    Args:
        x0: (B, ...) noise. x1: (B, ...) data. t: (B,) times in [0, 1].
    Returns:
        x_t: (B, ...) and the target velocity: (B, ...).
    """
    tb = broadcast_time(t, x0)
    return (1 - tb) * x0 + tb * x1, x1 - x0
