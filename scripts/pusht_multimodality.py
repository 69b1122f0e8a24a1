"""Sampled action chunks of every trained policy over the rendered Push-T frame, where demonstrations split.

    python scripts/pusht_multimodality.py [--episodes 0 5 12] [--samples 64]

The states are the first frames of the given episodes: there the agent has not touched the T yet and the
demonstrations choose a side to go around. For each policy setting with a final checkpoint under
outputs/pusht_study/, 64 chunks (the 8 executed actions) are sampled for the same observation and drawn
over the frame; regression's chunks coincide, the generative policies' may spread over several routes.
Writes report/figures/pusht_multimodality.png.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import lerobot_flowpolicies  # noqa: F401
from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env, place_state
from lerobot_flowpolicies.datasets.pusht_zarr import load_pusht_zarr
from lerobot_flowpolicies.study.settings import SETTINGS, checkpoint

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "outputs/pusht_study"
SHOWN = (
    "diffusion_ddpm100",
    "regression_unet",
    "flow_unet_k10",
    "flow_unet_k1",
    "flow_unet_reflow_k1",
    "meanflow_unet_k1",
)


def load(setting: str, step: int):
    run, overrides = SETTINGS[setting]
    path = checkpoint(WORK, run, step)
    cfg = PreTrainedConfig.from_pretrained(path)
    for key, value in overrides.items():
        setattr(cfg, key, value)
    policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(path))
    return policy, pre, post


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, nargs="+", default=[0, 5, 12])
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--step", type=int, default=20_000, help="the checkpoint (training step) to draw")
    parser.add_argument(
        "--zarr",
        default=str(REPO.parent / "shared/data/pusht/pusht_cchi_v7_replay.zarr"),
        help="the recorded block poses, to render the frames",
    )
    args = parser.parse_args()
    torch.manual_seed(0)
    shown = [s for s in SHOWN if checkpoint(WORK, SETTINGS[s][0], args.step).is_dir()]
    if not shown:
        raise SystemExit(f"no trained checkpoint at step {args.step} under {WORK}")
    dataset = LeRobotDataset(
        "flowpolicies/pusht_keypoints",
        delta_timestamps={"observation.state": [-0.1, 0.0], "observation.environment_state": [-0.1, 0.0]},
    )
    env = make_pusht_env()
    frames = [int(dataset.meta.episodes["dataset_from_index"][e]) for e in args.episodes]
    fig, axes = plt.subplots(len(frames), len(shown), figsize=(2.6 * len(shown), 2.7 * len(frames)), squeeze=False)
    recorded = load_pusht_zarr(args.zarr)["state"]  # dataset frame i is zarr frame i
    for col, setting in enumerate(shown):
        policy, pre, post = load(setting, args.step)
        for row, frame in enumerate(frames):
            item = dataset[frame]
            obs = {
                k: item[k][None].expand(args.samples, *item[k].shape)
                for k in ("observation.state", "observation.environment_state")
            }
            with torch.no_grad():
                batch = pre(obs)
                chunks = post(policy.predict_action_chunk(batch)).numpy()  # (samples, n_action_steps, 2), pixels of 512
            place_state(env, recorded[frame])
            ax = axes[row, col]
            ax.imshow(env._render(visualize=True), extent=(0, 512, 512, 0))
            for chunk in chunks:
                ax.plot(chunk[:, 0], chunk[:, 1], c="tab:red", lw=0.7, alpha=0.4)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(setting, fontsize=8)
            if col == 0:
                ax.set_ylabel(f"episode {args.episodes[row]}, frame 0", fontsize=8)
    fig.suptitle(
        f"{args.samples} sampled action chunks (8 actions) per policy, same observation, step {args.step}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(REPO / "report/figures/pusht_multimodality.png", dpi=110)


if __name__ == "__main__":
    main()
