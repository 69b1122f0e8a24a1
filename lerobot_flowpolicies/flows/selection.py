"""Choosing one of several samples drawn for the same condition: the one in the densest region among them, or the
action chunk that travels farthest."""

import torch
from torch import Tensor


def densest(candidates: Tensor, neighbours: int) -> Tensor:
    """(B, N, ...) candidates per batch element -> (B, ...): each element's candidate with the smallest distance
    to its `neighbours`-th nearest other candidate (the k-nearest-neighbour density estimate's mode among them), so
    that a sample between modes, or alone in a small one, is not chosen while a cluster of at least `neighbours` + 1
    candidates exists. Distances are Euclidean over each candidate's elements; ties go to the lowest index."""
    batch, n = candidates.shape[:2]
    if not 1 <= neighbours < n:
        raise ValueError(f"neighbours must be in [1, {n - 1}] for {n} candidates, got {neighbours}")
    flat = candidates.reshape(batch, n, -1)
    distances = torch.cdist(flat, flat, compute_mode="donot_use_mm_for_euclid_dist")  # (B, N, N)
    radius = distances.kthvalue(neighbours + 1, dim=-1).values  # (B, N): the + 1 skips the candidate itself
    return candidates[torch.arange(batch, device=candidates.device), radius.argmin(dim=-1)]


def farthest(candidates: Tensor, start: int, stop: int) -> Tensor:
    """(B, N, T, D) candidate chunks per batch element -> (B, T, D): each element's candidate whose steps `start` to
    `stop` - 1 end farthest from where they begin (Euclidean, over D); ties go to the lowest index."""
    travel = (candidates[:, :, stop - 1] - candidates[:, :, start]).norm(dim=-1)  # (B, N)
    return candidates[torch.arange(candidates.shape[0], device=candidates.device), travel.argmax(dim=-1)]
