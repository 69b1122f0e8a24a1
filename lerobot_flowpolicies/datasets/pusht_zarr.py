"""Convert the Diffusion Policy Push-T zarr (`pusht_cchi_v7_replay.zarr`) into a local LeRobotDataset (v3).

Usage:
    lerobot-flowpolicies-convert-pusht --zarr ../shared/data/pusht/pusht_cchi_v7_replay.zarr [--no-images]

Two datasets, at 10 fps, one episode per recorded demonstration:
- with images (default, `flowpolicies/pusht`): `observation.image` (96x96 RGB), `observation.state` (agent
  x, y) and `action` (2): the features of LeRobot's own `lerobot/pusht`, so an image policy sees only what
  `lerobot-eval --env.obs_type=pixels_agent_pos` gives it;
- `--no-images` (`flowpolicies/pusht_keypoints`): `observation.state`, `observation.environment_state`
  (gym-pusht's 16 keypoint coordinates, computed with gym-pusht's own code from the recorded block pose, see
  `pusht_state`) and `action`: what `--env.obs_type=environment_state_agent_pos` gives.
It is written to a hidden sibling directory and renamed into place only when complete.
"""

import argparse
import shutil
from pathlib import Path

import numpy as np
import zarr
from datasets.utils.logging import disable_progress_bar
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import HF_LEROBOT_HOME
from tqdm import tqdm

from lerobot_flowpolicies.datasets.pusht_state import keypoints, make_pusht_env, place_state

PUSHT_TASK = "Push the T-shaped block onto the T-shaped target."
PUSHT_FPS = 10
DEFAULT_REPO_ID = "flowpolicies/pusht"
DEFAULT_KEYPOINTS_REPO_ID = "flowpolicies/pusht_keypoints"


class PushTZarrError(ValueError):
    """The zarr is missing or is not a Diffusion Policy Push-T replay buffer."""


def load_pusht_zarr(path: str | Path) -> dict[str, np.ndarray]:
    """Read the replay buffer into memory: img (N,96,96,3) uint8, state (N,5), action (N,2), episode_ends (E,)."""
    path = Path(path)
    if not path.exists():
        raise PushTZarrError(f"No Push-T zarr at {path}")
    try:
        root = zarr.open_group(str(path), mode="r")
        arrays = {key: root["data"][key] for key in ("img", "state", "action")}
        episode_ends = np.asarray(root["meta"]["episode_ends"][:], dtype=np.int64)
    except (
        KeyError,
        ValueError,
        OSError,
    ) as e:  # zarr raises these for a missing group/array or bad metadata
        raise PushTZarrError(
            f"{path} is not a Diffusion Policy Push-T zarr (need data/img, data/state, data/action, "
            f"meta/episode_ends): {e}"
        ) from e
    n = arrays["state"].shape[0]
    expected = {"img": (n, 96, 96, 3), "state": (n, 5), "action": (n, 2)}
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise PushTZarrError(f"{path}: data/{key} has shape {arrays[key].shape}, expected {shape}")
    if len(episode_ends) == 0 or episode_ends[-1] != n or np.any(np.diff(episode_ends) <= 0):
        raise PushTZarrError(f"{path}: meta/episode_ends must increase strictly and end at {n} frames")
    data = {"state": arrays["state"][:].astype(np.float32), "action": arrays["action"][:].astype(np.float32)}
    data["img"] = arrays["img"]  # read per episode: 25,650 float32 images are 2.8 GB
    data["episode_ends"] = episode_ends
    return data


def pusht_features(with_images: bool) -> dict:
    """The image dataset's features (those of `lerobot/pusht`) or the keypoint dataset's."""
    if with_images:
        return {
            "observation.state": {"dtype": "float32", "shape": (2,), "names": {"motors": ["x", "y"]}},
            "action": {"dtype": "float32", "shape": (2,), "names": {"motors": ["x", "y"]}},
            "observation.image": {"dtype": "image", "shape": (96, 96, 3), "names": ["height", "width", "channel"]},
        }
    return {
        "observation.state": {"dtype": "float32", "shape": (2,), "names": {"motors": ["x", "y"]}},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (16,),
            "names": [f"keypoint_{i}_{axis}" for i in range(8) for axis in "xy"],
        },
        "action": {"dtype": "float32", "shape": (2,), "names": {"motors": ["x", "y"]}},
    }


def convert(
    zarr_path: str | Path,
    repo_id: str | None = None,
    root: str | Path | None = None,
    with_images: bool = True,
    max_episodes: int | None = None,
    overwrite: bool = False,
) -> LeRobotDataset:
    """Convert the zarr and return the finished dataset (read back from disk)."""
    repo_id = repo_id or (DEFAULT_REPO_ID if with_images else DEFAULT_KEYPOINTS_REPO_ID)
    root = Path(root) if root is not None else HF_LEROBOT_HOME / repo_id
    if root.exists():
        if not overwrite:
            raise FileExistsError(f"{root} exists; pass --overwrite to replace it")
        shutil.rmtree(root)
    data = load_pusht_zarr(zarr_path)
    starts = np.concatenate([[0], data["episode_ends"][:-1]])
    n_episodes = len(starts) if max_episodes is None else min(max_episodes, len(starts))

    partial = root.with_name(f".{root.name}.incomplete")
    shutil.rmtree(partial, ignore_errors=True)
    dataset = LeRobotDataset.create(
        repo_id,
        PUSHT_FPS,
        pusht_features(with_images),
        root=partial,
        robot_type="2d pointer",
        use_videos=False,
    )
    env = make_pusht_env()
    try:
        for start, end in tqdm(
            zip(starts[:n_episodes], data["episode_ends"][:n_episodes], strict=True),
            total=n_episodes,
            desc="Push-T episodes",
            unit="ep",
        ):
            images = np.asarray(data["img"][start:end]).round().clip(0, 255).astype(np.uint8) if with_images else None
            for i, frame_idx in enumerate(range(start, end)):
                state = data["state"][frame_idx]
                frame = {"observation.state": state[:2], "action": data["action"][frame_idx], "task": PUSHT_TASK}
                if with_images:
                    frame["observation.image"] = images[i]
                else:
                    place_state(env, state)
                    frame["observation.environment_state"] = keypoints(env)
                dataset.add_frame(frame)
            dataset.save_episode()
        dataset.finalize()
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    finally:
        env.close()
    partial.rename(root)
    return LeRobotDataset(repo_id, root=root)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zarr", required=True, help="path to pusht_cchi_v7_replay.zarr")
    parser.add_argument(
        "--repo-id",
        default=None,
        help=f"default {DEFAULT_REPO_ID} ({DEFAULT_KEYPOINTS_REPO_ID} with --no-images)",
    )
    parser.add_argument("--root", default=None, help="output directory (default: $HF_LEROBOT_HOME/<repo-id>)")
    parser.add_argument("--no-images", action="store_true", help="skip observation.image (fast keypoint-only dataset)")
    parser.add_argument("--max-episodes", type=int, default=None, help="convert only the first N episodes")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    args = parser.parse_args(argv)
    disable_progress_bar()  # one bar per episode from Hugging Face datasets; ours counts the episodes
    try:
        ds = convert(args.zarr, args.repo_id, args.root, not args.no_images, args.max_episodes, args.overwrite)
    except (PushTZarrError, FileExistsError) as e:
        parser.exit(2, f"error: {e}\n")
    print(f"Wrote {ds.num_episodes} episodes, {ds.num_frames} frames to {ds.root}")


if __name__ == "__main__":
    main()
