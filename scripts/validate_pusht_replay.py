"""Check the recorded Push-T demonstrations against gym-pusht: state placement, open-loop replay, coverage.

    python scripts/validate_pusht_replay.py --zarr ../shared/data/pusht/pusht_cchi_v7_replay.zarr

Writes report/results/pusht_replay.json (a summary and each episode's checks) and the figures
report/figures/pusht_replay_overlay.png and report/figures/pusht_replay_coverage.png (all under --out,
default report/), and prints the summary; report/report.md, section 1 discusses them.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from tqdm import tqdm

from lerobot_flowpolicies.datasets.pusht_replay import check_episode, image_error
from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env
from lerobot_flowpolicies.datasets.pusht_zarr import load_pusht_zarr

REPORT = Path(__file__).resolve().parents[1] / "report"


def summarize(rows: list[dict]) -> dict:
    keys = [k for k in rows[0] if k not in ("episode_index", "length")]
    summary = {
        k: {
            "median": float(np.median([r[k] for r in rows])),
            "mean": float(np.mean([r[k] for r in rows])),
            "min": float(np.min([r[k] for r in rows])),
            "max": float(np.max([r[k] for r in rows])),
        }
        for k in keys
    }
    summary["episodes"] = len(rows)
    summary["angle_first_better_images"] = int(
        sum(r["image_error_angle_first"] < r["image_error_position_first"] for r in rows)
    )
    for threshold in (0.9, 0.95):
        summary[f"recorded_max_coverage_above_{threshold}"] = int(
            sum(r["recorded_max_coverage"] > threshold for r in rows)
        )
        summary[f"replay_max_coverage_above_{threshold}"] = int(sum(r["replay_max_coverage"] > threshold for r in rows))
    return summary


def overlay_figure(data: dict, frame: int, path: Path) -> None:
    env = make_pusht_env()
    state, image = data["state"][frame], np.asarray(data["img"][frame]).astype(np.uint8)
    panels = [("recorded image", image)]
    for order, label in (("angle_first", "angle first (ours)"), ("set_state", "gym-pusht reset_to_state")):
        err = image_error(env, state, image, order)
        render = env._render()
        panels.append((f"{label}\n|diff| {err:.1f}", (0.5 * image + 0.5 * render).astype(np.uint8)))
    fig, axes = plt.subplots(1, 3, figsize=(9, 3.3))
    for ax, (title, img) in zip(axes, panels, strict=True):
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(f"frame {frame}: recorded image vs gym-pusht render of the recorded state (50/50 blend)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zarr", required=True)
    parser.add_argument("--max-episodes", type=int, default=None)
    parser.add_argument("--out", type=Path, default=REPORT)
    args = parser.parse_args()

    data = load_pusht_zarr(args.zarr)
    ends = data["episode_ends"]
    starts = np.concatenate([[0], ends[:-1]])
    n = len(ends) if args.max_episodes is None else min(args.max_episodes, len(ends))
    env = make_pusht_env()
    rows = []
    for ep in tqdm(range(n), desc="replaying episodes", unit="ep"):
        s, e = starts[ep], ends[ep]
        rows.append(
            check_episode(env, ep, data["state"][s:e], data["action"][s:e], np.asarray(data["img"][s:e])).to_dict()
        )
    summary = summarize(rows)

    (args.out / "results").mkdir(parents=True, exist_ok=True)
    (args.out / "figures").mkdir(parents=True, exist_ok=True)
    (args.out / "results" / "pusht_replay.json").write_text(
        json.dumps({"summary": summary, "episodes": rows}, indent=1)
    )
    overlay_figure(data, int(starts[min(1, n - 1)]) + 40, args.out / "figures" / "pusht_replay_overlay.png")

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].hist([r["recorded_max_coverage"] for r in rows], bins=30, range=(0, 1), label="recorded states", alpha=0.7)
    axes[0].hist([r["replay_max_coverage"] for r in rows], bins=30, range=(0, 1), label="open-loop replay", alpha=0.7)
    axes[0].axvline(0.95, color="k", ls="--", lw=1, label="success threshold")
    axes[0].set(xlabel="best coverage in the episode", ylabel="episodes")
    axes[0].legend(fontsize=8)
    axes[1].hist([r["replay_block_position_error_final"] for r in rows], bins=30)
    axes[1].set(xlabel="replay: final block position error (px of 512)", ylabel="episodes")
    fig.tight_layout()
    fig.savefig(args.out / "figures" / "pusht_replay_coverage.png", dpi=120)
    plt.close(fig)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
