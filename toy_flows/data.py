"""Source and target point clouds: 3000 fixed N(0, I) points, and 150 target points repeated to 3000."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

N_POINTS = 3000
N_TARGET = 150
N_FRESH_DRAWS = 10


def pentagon_clusters(n: int = N_TARGET, seed: int = 0, radius: float = 3.0, std: float = 0.25) -> np.ndarray:
    """(n, 2): five separated Gaussian clusters at the vertices of a regular pentagon (empty centre)."""
    rng = np.random.default_rng(seed)
    angles = np.pi / 2 + 2 * np.pi * np.arange(5) / 5
    centres = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return (centres[np.arange(n) % 5] + std * rng.standard_normal((n, 2))).astype(np.float32)


def load_target(path: str | Path) -> np.ndarray:
    """An (N, 2) array of target points from a .npy file, with one clear error otherwise."""
    points = np.load(path)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2 or not np.isfinite(points).all():
        raise ValueError(f"{path}: expected a finite (N >= 2, 2) array of points, got shape {points.shape}")
    return points.astype(np.float32)


@dataclass
class ToyData:
    """x0: (n, 2) fixed source noise; x1: (n, 2) the target points repeated (and shuffled); target_points:
    (N, 2) the distinct target points; fresh_noise: (R, n, 2), R held-out draws of source noise (draw i from
    seed + 10000 + i). n is 3000 by default."""

    x0: Tensor
    x1: Tensor
    target_points: Tensor
    fresh_noise: Tensor

    @classmethod
    def make(
        cls, seed: int = 0, target: np.ndarray | None = None, n: int = N_POINTS, fresh_draws: int = N_FRESH_DRAWS
    ) -> "ToyData":
        target = pentagon_clusters(seed=seed) if target is None else target
        g = torch.Generator().manual_seed(seed)
        reps = -(-n // len(target))
        x1 = torch.from_numpy(np.tile(target, (reps, 1))[:n])
        x1 = x1[torch.randperm(n, generator=g)]
        x0 = torch.randn(n, 2, generator=g)
        fresh = torch.stack(
            [torch.randn(n, 2, generator=torch.Generator().manual_seed(seed + 10_000 + i)) for i in range(fresh_draws)]
        )
        return cls(x0=x0, x1=x1, target_points=torch.from_numpy(target), fresh_noise=fresh)

    def perfect_sample(self, seed: int) -> Tensor:
        """(n, 2) draws, with replacement, from the target points themselves: the finite-sample floor."""
        g = torch.Generator().manual_seed(seed)
        return self.target_points[torch.randint(len(self.target_points), (len(self.x1),), generator=g)]
