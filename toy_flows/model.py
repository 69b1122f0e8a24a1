"""The network for every toy method: an MLP of the point and one or two times."""

import torch
from torch import Tensor, nn


class MLP(nn.Module):
    """(x (N, 2), *times (N,)) -> (N, 2). `n_times` = 1 for a velocity v(x, t), 2 for MeanFlow's
    u(z, t, t_end) (fed t and t_end - t), 0 for a one-step map of the noise."""

    def __init__(self, n_times: int = 1, hidden: int = 256, depth: int = 3, dim: int = 2):
        super().__init__()
        self.n_times = n_times
        layers, width = [], dim + n_times
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.SiLU()]
            width = hidden
        self.net = nn.Sequential(*layers, nn.Linear(width, dim))

    def forward(self, x: Tensor, *times: Tensor) -> Tensor:
        if len(times) != self.n_times:
            raise ValueError(f"expected {self.n_times} time inputs, got {len(times)}")
        if self.n_times == 2:
            times = (times[0], times[1] - times[0])
        return self.net(torch.cat([x, *(t[:, None] for t in times)], dim=1))
