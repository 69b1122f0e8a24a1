"""Couplings between a batch of noise and a batch of data: independent, or minibatch optimal transport."""

import numpy as np
import ot
import torch
from torch import Tensor

COUPLINGS = ("independent", "minibatch_ot")


def ot_pairing(x0: Tensor, x1: Tensor) -> Tensor:
    """The exact optimal-transport pairing (squared Euclidean cost) between two equal-size batches.

    With uniform weights on equal-size sets the exact plan is a permutation (Birkhoff), which POT's
    network-simplex solver returns; we read it off as an index.

    Args:
        x0: (B, ...) and x1: (B, ...), flattened over the trailing dims for the cost.
    Returns:
        (B,) long tensor `j` such that (x0[i], x1[j[i]]) are the optimal pairs.
    """
    if x0.shape[0] != x1.shape[0]:
        raise ValueError(f"ot_pairing needs equal batch sizes, got {x0.shape[0]} and {x1.shape[0]}")
    cost = ot.dist(x0.detach().flatten(1).double().cpu().numpy(), x1.detach().flatten(1).double().cpu().numpy())
    n = x0.shape[0]
    plan = ot.emd(np.full(n, 1.0 / n), np.full(n, 1.0 / n), cost)
    return torch.from_numpy(plan.argmax(axis=1)).to(x0.device)


def couple(x0: Tensor, x1: Tensor, coupling: str) -> Tensor:
    """Return the noise batch re-ordered so that (x0_out[i], x1[i]) follow `coupling`.

    Only the noise is re-ordered: the data keeps its place, so whatever conditions each data sample
    (an observation, in a policy) stays attached to it.
    """
    if coupling == "independent":
        return x0
    if coupling == "minibatch_ot":
        return x0[ot_pairing(x1, x0)]
    raise ValueError(f"Unknown coupling {coupling!r}; choose one of {COUPLINGS}")
