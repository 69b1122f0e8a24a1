"""Draw reflow's coupling once (Liu et al. 2023, Alg. 1) from a trained `flow_unet` teacher, or from LeRobot's
`diffusion` with its DDIM sampler (eta = 0), deterministic from the noise as well.

    lerobot-flowpolicies-reflow-pairs --teacher PATH --repo-id ID [--root DIR] [--pairs-per-frame 4] --output FILE

Writes the table of `reflow_pairs`. The online teacher (`--policy.reflow_teacher_path`) instead solves the ODE
for fresh noise at every training step: the limit of infinitely many pairs, at `reflow_teacher_steps` extra
UNet calls per step.
"""

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import OBS_IMAGES
from torch import Tensor
from tqdm import tqdm

from lerobot_flowpolicies.common.reflow_pairs import pairs_metadata, save_reflow_pairs
from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetPolicy


class PairTeacher(NamedTuple):
    """A trained checkpoint as reflow's teacher: its config, its observation encoder (a preprocessed batch ->
    (B, global_cond_dim)) and its deterministic map (noise x0 (B, horizon, action_dim), condition) -> normalized
    actions (B, horizon, action_dim)."""

    config: PreTrainedConfig
    encode: Callable[[dict[str, Tensor]], Tensor]
    solve: Callable[[Tensor, Tensor], Tensor]


def load_pair_teacher(teacher_path: str | Path, num_steps: int) -> PairTeacher:
    """The checkpoint at `teacher_path`, frozen: a `flow_unet` policy solving its ODE in `num_steps` Euler steps, or
    LeRobot's `diffusion` sampling with DDIM in `num_steps` steps (its own scheduler's settings otherwise)."""
    config = PreTrainedConfig.from_pretrained(teacher_path)
    if config.type == FlowUnetPolicy.name:
        flow = FlowUnetPolicy.from_pretrained(teacher_path, config=config).eval().diffusion
        return PairTeacher(config, flow.encode_observations, lambda x0, cond: flow.solve(x0, cond, num_steps))
    if config.type == DiffusionPolicy.name:
        config.noise_scheduler_type, config.num_inference_steps = "DDIM", num_steps
        ddim = DiffusionPolicy.from_pretrained(teacher_path, config=config).eval().diffusion
        return PairTeacher(
            config,
            ddim._prepare_global_conditioning,
            lambda x0, cond: ddim.conditional_sample(len(x0), global_cond=cond, noise=x0),
        )
    raise TypeError(f"{teacher_path} holds a '{config.type}' policy; a reflow teacher is flow_unet or diffusion")


@torch.no_grad()
def generate_reflow_pairs(
    teacher_path: str | Path,
    repo_id: str,
    output: str | Path,
    root: str | Path | None = None,
    pairs_per_frame: int = 4,
    num_steps: int = 10,
    batch_size: int = 256,
    seed: int = 0,
) -> Path:
    """Map `pairs_per_frame` noise chunks to the teacher's actions (`load_pair_teacher`, `num_steps` steps) for the
    observation window of every frame of the dataset, and save the table (see `load_reflow_pairs`)."""
    if pairs_per_frame < 1 or num_steps < 1:
        raise ValueError(f"pairs_per_frame and num_steps must be >= 1, got {pairs_per_frame} and {num_steps}")
    teacher = load_pair_teacher(teacher_path, num_steps)
    config = teacher.config
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    dataset = LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(config, meta))
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(teacher_path))
    shape = (dataset.num_frames, pairs_per_frame, config.horizon, config.action_feature.shape[0])
    noise, action = torch.randn(shape, generator=torch.Generator().manual_seed(seed)), torch.empty(shape)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False)
    for batch in tqdm(loader, desc=f"reflow pairs ({pairs_per_frame} per frame, {num_steps} steps)"):
        index = batch["index"]
        batch = preprocessor(batch)
        if config.image_features:
            batch[OBS_IMAGES] = torch.stack([batch[key] for key in config.image_features], dim=-4)
        cond = teacher.encode(batch).repeat_interleave(pairs_per_frame, dim=0)
        x0 = noise[index].flatten(0, 1).to(cond.device)
        action[index] = teacher.solve(x0, cond).unflatten(0, (-1, pairs_per_frame)).cpu()
    description = {
        "teacher": str(teacher_path),
        "teacher_type": config.type,
        "teacher_steps": num_steps,
        "repo_id": repo_id,
        "num_frames": dataset.num_frames,
        "pairs_per_frame": pairs_per_frame,
        "horizon": config.horizon,
        "n_obs_steps": config.n_obs_steps,
        "seed": seed,
    }
    return save_reflow_pairs(noise, action, description, output)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teacher", required=True, help="a flow_unet or diffusion pretrained_model folder")
    parser.add_argument("--repo-id", required=True, help="the LeRobotDataset the student will train on")
    parser.add_argument("--root", default=None, help="its local folder (default: $HF_LEROBOT_HOME/<repo-id>)")
    parser.add_argument("--output", required=True, help="the .safetensors file to write")
    parser.add_argument("--pairs-per-frame", type=int, default=4)
    parser.add_argument("--num-steps", type=int, default=10, help="the teacher's Euler (DDIM) steps per pair")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    path = generate_reflow_pairs(
        args.teacher,
        args.repo_id,
        args.output,
        args.root,
        args.pairs_per_frame,
        args.num_steps,
        args.batch_size,
        args.seed,
    )
    print(f"Wrote {path}: {json.dumps(pairs_metadata(path))}")


if __name__ == "__main__":
    main()
