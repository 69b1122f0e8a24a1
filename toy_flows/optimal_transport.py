"""Optimal-transport couplings and distances for the toy study, on POT."""

import numpy as np
import ot
import torch
from torch import Tensor

from lerobot_flowpolicies.flows import ot_pairing


def sample_plan(x0: Tensor, x1: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Pairs from POT's exact plan between two equal-size batches: (x0, x1[j], j), j a permutation."""
    j = ot_pairing(x0, x1)
    return x0, x1[j], j


def barycentric_partners(x: Tensor, y: Tensor) -> Tensor:
    """(len(x), 2): each point of x replaced by the mean of its partners under POT's exact plan between
    uniform weights on x and on y (any sizes). Regressing x on these is a gradient step on W2^2(x, y)."""
    xd, yd = x.detach().double().cpu().numpy(), y.detach().double().cpu().numpy()
    plan = ot.emd(np.full(len(xd), 1 / len(xd)), np.full(len(yd), 1 / len(yd)), ot.dist(xd, yd))
    return torch.from_numpy(plan @ yd / plan.sum(1, keepdims=True)).to(x.dtype)


def wasserstein(x: Tensor, y: Tensor, p: int = 2) -> float:
    """Exact W_p between two point sets with uniform weights (POT's network simplex)."""
    a, b = x.detach().double().cpu().numpy(), y.detach().double().cpu().numpy()
    cost = ot.dist(a, b, metric="sqeuclidean" if p == 2 else "euclidean")
    value = ot.emd2(np.full(len(a), 1 / len(a)), np.full(len(b), 1 / len(b)), cost, numItermax=10_000_000)
    return float(value ** (1 / p))


def minibatch_pairing(x0: Tensor, x1: Tensor, batch_size: int, seed: int = 0) -> Tensor:
    """The coupling that minibatch OT training sees: shuffle both sets, split them into batches of
    `batch_size`, and pair optimally inside each batch. Returns j with (x0[i], x1[j[i]]) the pairs."""
    g = torch.Generator().manual_seed(seed)
    n = len(x0)
    i0, i1 = torch.randperm(n, generator=g), torch.randperm(n, generator=g)
    j = torch.empty(n, dtype=torch.long)
    for s in range(0, n, batch_size):
        a, b = i0[s : s + batch_size], i1[s : s + batch_size]
        j[a] = b[ot_pairing(x0[a], x1[b])]
    return j


def coupling_cost(x0: Tensor, x1: Tensor, j: Tensor) -> float:
    """Mean squared distance of the pairs (x0[i], x1[j[i]])."""
    return float((x0 - x1[j]).pow(2).sum(1).mean())
