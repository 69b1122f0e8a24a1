"""The toy study's numbers over draws of fresh noise: W2 and W1 per draw, and paired differences of W2."""

import torch
from torch import Tensor

from toy_flows.optimal_transport import wasserstein


def distances(samples: list[Tensor], x1: Tensor, name: str = "") -> dict:
    """W2 and W1 of each sample set (N, 2) to x1: their means (keys w2_<name>, w1_<name>), standard deviations
    (..._sd) and the values per set (..._draws)."""
    out = {}
    for metric, p in (("w2", 2), ("w1", 1)):
        key = f"{metric}_{name}" if name else metric
        values = torch.tensor([wasserstein(x, x1, p=p) for x in samples], dtype=torch.float64)
        out |= {key: float(values.mean()), f"{key}_sd": float(values.std()), f"{key}_draws": values.tolist()}
    return out


def paired_difference(w2: list[float], reference: list[float]) -> dict:
    """W2 values `w2` minus `reference`'s on the same draws: the mean difference (w2_difference), its standard
    error (w2_difference_se), the draws on which `w2` is lower (draws_lower) and their number (draws)."""
    diff = torch.tensor(w2, dtype=torch.float64) - torch.tensor(reference, dtype=torch.float64)
    return {
        "w2_difference": float(diff.mean()),
        "w2_difference_se": float(diff.std() / len(diff) ** 0.5),
        "draws_lower": int((diff < 0).sum()),
        "draws": len(diff),
    }


def paired_cells(difference: dict) -> str:
    """Two markdown cells of a `paired_difference`: "+0.050 ± 0.150 | 1 of 2"."""
    d = difference
    return f"{d['w2_difference']:+.3f} ± {d['w2_difference_se']:.3f} | {d['draws_lower']} of {d['draws']}"
