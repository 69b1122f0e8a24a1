"""What a policy samples where the Push-T demonstrations split (`split_states`): its action chunks for a
frame's observation, and their spread."""

from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_flowpolicies.study.evaluation import load_policy


def spread(chunks: np.ndarray) -> float:
    """RMS distance of the chunks' (n, horizon, 2) last actions to their mean, pixels."""
    last = chunks[:, -1]
    return float(((last - last.mean(0)) ** 2).sum(-1).mean() ** 0.5)


def sample_chunks(
    checkpoint: Path, overrides: dict, dataset: LeRobotDataset, frames: list[int], samples: int
) -> np.ndarray:
    """(frames, samples, n_action_steps, 2) executed action chunks, pixels, that `checkpoint` with evaluation-time
    `overrides` samples for each dataset frame's observation; seeded the same for every checkpoint."""
    policy, pre, post = load_policy(checkpoint, overrides)
    torch.manual_seed(0)
    out = []
    for frame in frames:
        item = dataset[frame]
        batch = {
            k: item[k][None].expand(samples, *item[k].shape)
            for k in ("observation.state", "observation.environment_state")
        }
        with torch.no_grad():
            out.append(post(policy.predict_action_chunk(pre(batch))).numpy())
    return np.stack(out)
