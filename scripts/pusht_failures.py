"""Where the far-off failures of Push-T settings end: with the block against a wall, or left where it started.

    python scripts/pusht_failures.py [--settings S ...] [--wall-px 10] [--zarr PATH]

For each setting (default: the one-call student restarted after a stall, as shipped, flow K = 10 and
DDPM-100), the env seeds on which its 500-episode evaluation
(report/results/pusht/<setting>/episodes500_step_<N>.json) stayed below a max reward of 0.5 are rolled out
again, one env at a time (so the policy's noise differs from that evaluation's, the env's start does not), from
the checkpoint and overrides the study evaluated. Each episode records its max reward,
success, the first step at which the block came within --wall-px of a wall (gym-pusht's walls' inner faces at 7
and 504 px) and the block's largest distance from where it started. The recorded demonstrations are measured
the same way: the share of their frames with the block that close to a wall. Writes
report/results/pusht_failures.json (each setting's rows and counts; settings not run this time keep their rows,
and the counts of all are recomputed with this run's thresholds).
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation
from tqdm import tqdm

from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env, place_state, wall_distance
from lerobot_flowpolicies.datasets.pusht_zarr import load_pusht_zarr
from lerobot_flowpolicies.study.evaluation import load_policy
from lerobot_flowpolicies.study.runner import Study
from lerobot_flowpolicies.study.settings import LARGE_EVAL_PREFIX, SETTINGS, SHIPPED_DEFAULTS
from lerobot_flowpolicies.study.tables import FAR_OFF, far_off

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "report/results/pusht_failures.json"
DEFAULT = (
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
    SHIPPED_DEFAULTS["flow_unet_reflow_warm"][0],
    "flow_unet_k10",
    "diffusion_ddpm100",
)
EPISODE_STEPS = 300


def rollout(policy, pre, post, env_seed: int, wall_px: float) -> dict:
    """One episode of `policy` from env seed `env_seed`, its noise seeded with it."""
    env = make_pusht_env()
    obs, _ = env.reset(seed=env_seed)
    policy.reset()
    torch.manual_seed(env_seed)
    start = np.array(env.block.position)
    max_reward, success, at_wall, block_moved = 0.0, False, None, 0.0
    for step in range(EPISODE_STEPS):
        batch = preprocess_observation({key: value[None] for key, value in obs.items()})
        with torch.no_grad():
            action = post(policy.select_action(pre(batch))).numpy()[0]
        obs, reward, success, _, _ = env.step(action)
        max_reward = max(max_reward, float(reward))
        block_moved = max(block_moved, float(np.linalg.norm(np.array(env.block.position) - start)))
        if at_wall is None and wall_distance(env) < wall_px:
            at_wall = step
        if success:
            break
    return {
        "env_seed": env_seed,
        "max_reward": max_reward,
        "success": bool(success),
        "at_wall_step": at_wall,
        "block_moved_px": block_moved,
    }


def far_off_seeds(setting: str) -> tuple[int, list[int]]:
    """(final step, env seeds with max reward < FAR_OFF) of `setting`'s 500-episode result."""
    (path,) = (REPO / "report/results/pusht" / setting).glob(f"{LARGE_EVAL_PREFIX}step_*.json")
    result = json.loads(path.read_text())
    return result["step"], [result["env_seeds"][0] + i for i in sorted(far_off(result))]


def demonstrations_at_wall(zarr: str, wall_px: float) -> float:
    """The share of the recorded frames whose block lies within `wall_px` of a wall."""
    data = load_pusht_zarr(zarr)
    env = make_pusht_env()
    near = 0
    for state in data["state"]:
        place_state(env, state)
        near += wall_distance(env) < wall_px
    return near / len(data["state"])


def counts(rows: list[dict], still_px: float) -> dict:
    """What the episodes that ended far off again have in common: the block at a wall (from the start, or
    later) or moved less than `still_px` from where it started."""
    far = [r for r in rows if r["max_reward"] < FAR_OFF]
    return {
        "far_off_in_evaluation": len(rows),
        "far_off_again": len(far),
        "block_at_wall_from_the_start": sum(r["at_wall_step"] == 0 for r in far),
        "block_pushed_to_a_wall": sum(bool(r["at_wall_step"]) for r in far),
        f"block_moved_less_than_{still_px:g}_px": sum(r["block_moved_px"] < still_px for r in far),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--settings", nargs="+", default=list(DEFAULT), choices=SETTINGS)
    parser.add_argument("--wall-px", type=float, default=10.0)
    parser.add_argument("--still-px", type=float, default=30.0, help="a quarter of the T's 120 px bar")
    parser.add_argument("--zarr", default=str(REPO.parent / "shared/data/pusht/pusht_cchi_v7_replay.zarr"))
    args = parser.parse_args()
    study = Study.in_repo(REPO)
    out = json.loads(OUT.read_text()) if OUT.exists() else {"settings": {}}
    out |= {"wall_px": args.wall_px, "still_px": args.still_px}
    out["demonstration_frames_at_wall"] = demonstrations_at_wall(args.zarr, args.wall_px)
    for setting in args.settings:
        step, seeds = far_off_seeds(setting)
        policy, pre, post = load_policy(*study.setting_checkpoint(setting, step))
        rows = [rollout(policy, pre, post, seed, args.wall_px) for seed in tqdm(seeds, desc=setting)]
        out["settings"][setting] = {"step": step, "episodes": rows}
    for setting, entry in out["settings"].items():
        entry["counts"] = counts(entry["episodes"], args.still_px)
        print(setting, entry["counts"])
    share = out["demonstration_frames_at_wall"]
    print(f"demonstration frames with the block within {args.wall_px} px of a wall: {share:.4f}")
    OUT.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
