"""Sampled action chunks of every trained policy over the rendered Push-T frame, where demonstrations split.

    python scripts/pusht_multimodality.py [--settings S ...] [--figure PNG] [--frames F ...] [--samples 64]
                                          [--step 20000]

The states (rows) are dataset frames where the human demonstrations split (`study/split_states.py`): among
the 16 other episodes' nearest states (keypoints + agent position), the next 8 actions fall most cleanly
into two groups. The first column draws those 16 demonstrated chunks from the frame's agent position; each
next column draws 64 chunks (the 8 executed actions) that a policy setting with a final checkpoint under
outputs/pusht_study/ samples for the same observation. Regression's chunks coincide; a generative policy
that learned the split covers both groups. Each panel is labelled with the spread of the chunks' last
actions (RMS distance to their mean, pixels of the 512 x 512 workspace). Writes
report/figures/pusht_multimodality.png (or --figure) and report/results/pusht_multimodality.json (frames,
spreads; settings not drawn this time keep theirs). The sampled chunks are kept in
report/results/pusht_multimodality_chunks.npz, so that a setting whose checkpoint is gone (checkpoints are not
committed) is drawn again from its saved samples. Each setting's samples are seeded alike.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env, place_state
from lerobot_flowpolicies.datasets.pusht_zarr import load_pusht_zarr
from lerobot_flowpolicies.study.multimodality import sample_chunks, spread
from lerobot_flowpolicies.study.settings import SETTINGS, checkpoint
from lerobot_flowpolicies.study.split_states import episode_of, find_split_states, neighbour_chunks

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "outputs/pusht_study"
SPREADS = REPO / "report/results/pusht_multimodality.json"
CHUNKS = REPO / "report/results/pusht_multimodality_chunks.npz"  # setting -> (frames, samples, 8, 2) pixels
SHOWN = (
    "diffusion_ddpm100",
    "regression_unet",
    "flow_unet_k10",
    "flow_unet_k1",
    "flow_unet_reflow_k1",
    "meanflow_unet_k1",
)
NEIGHBOURS, HORIZON = 16, 8


def draw(ax, frame_image: np.ndarray, chunks: np.ndarray, title: str | None, colour: str) -> None:
    ax.imshow(frame_image, extent=(0, 512, 512, 0))
    for chunk in chunks:
        ax.plot(chunk[:, 0], chunk[:, 1], c=colour, lw=0.7, alpha=0.4)
    ax.text(8, 500, f"spread {spread(chunks):.1f} px", fontsize=7, color="white", backgroundcolor="black")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--settings", nargs="+", default=list(SHOWN), choices=SETTINGS, help="columns, in order")
    parser.add_argument("--figure", type=Path, default=REPO / "report/figures/pusht_multimodality.png")
    parser.add_argument("--frames", type=int, nargs="+", help="dataset frames (default: 3 split states)")
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--step", type=int, default=20_000, help="the checkpoints (training step) to sample")
    parser.add_argument(
        "--zarr",
        default=str(REPO.parent / "shared/data/pusht/pusht_cchi_v7_replay.zarr"),
        help="the recorded block poses, to render the frames",
    )
    args = parser.parse_args()
    saved = dict(np.load(CHUNKS)) if CHUNKS.exists() else {}
    trained = [s for s in args.settings if checkpoint(WORK, SETTINGS[s][0], args.step).is_dir()]
    shown = [s for s in args.settings if s in trained or s in saved]
    if not shown:
        raise SystemExit(f"no checkpoint at step {args.step} under {WORK} nor saved samples of {args.settings}")
    dataset = LeRobotDataset(
        "flowpolicies/pusht_keypoints",
        delta_timestamps={"observation.state": [-0.1, 0.0], "observation.environment_state": [-0.1, 0.0]},
    )
    columns = dataset.hf_dataset.with_format("numpy")[:]
    obs = np.concatenate([columns["observation.state"], columns["observation.environment_state"]], axis=1)
    actions, episode_ends = columns["action"], np.asarray(dataset.meta.episodes["dataset_to_index"])
    frames = args.frames or find_split_states(obs, actions, episode_ends, k=NEIGHBOURS, horizon=HORIZON)
    previous = json.loads(SPREADS.read_text()) if SPREADS.exists() else {}
    if previous and (previous["frames"], previous["samples"]) != (frames, args.samples):
        previous, saved = {}, {}  # other states: nothing earlier applies
    drawn_at = previous.get("steps", {}) | {s: args.step for s in trained}
    recorded = load_pusht_zarr(args.zarr)["state"]  # dataset frame i is zarr frame i
    env = make_pusht_env()
    images = []
    for frame in frames:
        place_state(env, recorded[frame])
        images.append(env._render(visualize=True))

    n_cols = len(shown) + 1
    fig, axes = plt.subplots(len(frames), n_cols, figsize=(2.6 * n_cols, 2.7 * len(frames)), squeeze=False)
    spreads: dict[str, dict] = previous.get("last_action_spread_px", {}) | {"demonstrations": {}}
    for row, frame in enumerate(frames):
        demos = neighbour_chunks(obs, actions, episode_ends, frame, NEIGHBOURS, HORIZON)[0] + obs[frame, :2]
        title = f"{NEIGHBOURS} nearest demonstrations" if row == 0 else None
        draw(axes[row, 0], images[row], demos, title, "tab:green")
        spreads["demonstrations"][str(frame)] = spread(demos)
        axes[row, 0].set_ylabel(f"frame {frame} (episode {episode_of(episode_ends, frame)})", fontsize=8)
    for col, setting in enumerate(shown, start=1):
        if setting in trained:
            run, overrides = SETTINGS[setting]
            saved[setting] = sample_chunks(checkpoint(WORK, run, args.step), overrides, dataset, frames, args.samples)
        spreads[setting] = {}
        for row, frame in enumerate(frames):
            chunks = saved[setting][row]
            draw(axes[row, col], images[row], chunks, setting if row == 0 else None, "tab:red")
            spreads[setting][str(frame)] = spread(chunks)
    steps = ", ".join(str(step) for step in sorted({drawn_at[s] for s in shown}))
    fig.suptitle(
        f"Where demonstrations split: {args.samples} sampled action chunks\n(8 actions) per policy, same "
        f"observation, checkpoint step {steps}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(args.figure, dpi=110)
    np.savez_compressed(CHUNKS, **saved)
    result = {"steps": drawn_at, "frames": frames, "samples": args.samples, "last_action_spread_px": spreads}
    SPREADS.write_text(json.dumps(result, indent=1))
    print(json.dumps(spreads, indent=1))


if __name__ == "__main__":
    main()
