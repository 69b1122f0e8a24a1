"""The image tier of the Push-T study in one run: LeRobot's `diffusion` and our `flow_unet` trained on images with
the Diffusion Policy paper's configuration (configs/pusht_image_gpu.json), evaluated, timed, written as JSON.

    python scripts/image_study.py --zarr ../shared/data/pusht/pusht_cchi_v7_replay.zarr --out outputs/image_study_out \
        --device cuda --time-budget-s 180 --eval-episodes 25
    python scripts/image_study.py --zarr ... --out ... --device cpu --toy      # the same path at toy size

1. Converts the zarr with images (observation.image 96x96 RGB, observation.state, action) under --work.
2. Trains `diffusion`, then `flow_unet`, with `lerobot-train` (one checkpoint, at the end). With --steps N both
   train N steps. With --time-budget-s S (the wall time of all training) a short warm-up run of `diffusion`
   measures the step time (its log) and the fixed cost of a run (start-up and final save: its wall time less
   its steps); both policies then train the same number of steps, those that fill half of what the warm-up
   left of S. Runs are sized up front rather than stopped, so lerobot-train's cosine schedule ends where
   training does.
3. Times `predict_action_chunk` at batch 1 on --device (median of 5 calls after 3 warm-ups, synchronised on
   CUDA) and counts its UNet calls (NFE), for each setting.
4. Evaluates every setting (diffusion: DDPM-100 and DDIM-10; flow_unet: K = 10 and K = 1) with `lerobot-eval`
   on --eval-episodes episodes from env seed 100000, the four at once.
5. Writes --out/image_study.json after every stage, and the training and evaluation logs beside it (a few flat
   files; checkpoints stay under --work).

How each stage measures: `lerobot_flowpolicies.study.image_study`.
"""

import argparse
import json
import sys
import time
from importlib.metadata import version
from pathlib import Path

import torch

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.datasets.pusht_zarr import DEFAULT_REPO_ID, convert
from lerobot_flowpolicies.study.image_study import (
    CONFIG,
    RUNS,
    STUDY_SETTINGS,
    TOY_EPISODES,
    TOY_STEPS,
    TOY_WARMUP_STEPS,
    WARMUP_STEPS,
    ImageStudy,
    budgeted_steps,
    chunk_latency,
    device_name,
)
from lerobot_flowpolicies.study.machine import describe_machine, git_revision
from lerobot_flowpolicies.study.settings import SETTINGS

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zarr", type=Path, required=True, help="pusht_cchi_v7_replay.zarr")
    parser.add_argument("--out", type=Path, required=True, help="where image_study.json and the logs go")
    parser.add_argument("--work", type=Path, default=REPO / "outputs/image_study", help="dataset and checkpoints")
    parser.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument("--steps", type=int, help=f"training steps of each policy (default with --toy: {TOY_STEPS})")
    budget.add_argument("--time-budget-s", type=float, help="wall seconds of all training, warm-up included")
    parser.add_argument("--eval-episodes", type=int, help="episodes per setting (default 50; 1 with --toy)")
    parser.add_argument("--toy", action="store_true", help="3 episodes, UNet (16, 32, 64), batch 4, 16 env steps")
    args = parser.parse_args()
    if args.steps is None and args.time_budget_s is None:
        if not args.toy:
            parser.error("give --steps or --time-budget-s")
        args.steps = TOY_STEPS
    args.eval_episodes = args.eval_episodes or (1 if args.toy else 50)
    args.out.mkdir(parents=True, exist_ok=True)
    args.work.mkdir(parents=True, exist_ok=True)
    study = ImageStudy(REPO, args.work, args.out, args.device, args.toy)

    result = {
        "study": "Push-T from images: diffusion (DDPM-100, DDIM-10) and flow_unet (K = 10, 1), one budget",
        "config": CONFIG,
        "toy": args.toy,
        "device": device_name(args.device),
        "machine": describe_machine(),
        "torch": torch.__version__,
        "lerobot": version("lerobot"),
        "git_revision": git_revision(REPO),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "time_budget_s": args.time_budget_s,
    }

    def write() -> None:
        (args.out / "image_study.json").write_text(json.dumps(result, indent=1))

    start = time.perf_counter()
    dataset = convert(
        args.zarr,
        DEFAULT_REPO_ID,
        args.work / "dataset",
        with_images=True,
        max_episodes=TOY_EPISODES if args.toy else None,
        overwrite=True,
    )
    result["dataset"] = {
        "zarr": str(args.zarr),
        "episodes": dataset.num_episodes,
        "frames": dataset.num_frames,
        "convert_wall_s": time.perf_counter() - start,
    }
    write()

    steps = args.steps
    if args.time_budget_s is not None:
        warmup = study.train("diffusion", "warmup", TOY_WARMUP_STEPS if args.toy else WARMUP_STEPS)
        result["warmup"] = warmup
        steps = budgeted_steps(args.time_budget_s, warmup)
    result["trainings"] = {}
    for run in RUNS:
        result["trainings"][run] = study.train(run, run, steps)
        write()

    result["settings"] = {}
    for setting in STUDY_SETTINGS:
        run, overrides = SETTINGS[setting]
        training = result["trainings"][run]
        result["settings"][setting] = {
            "training_run": run,
            "overrides": overrides,
            "steps": training["steps"],
            "steps_per_s": training["steps_per_s"],
            **chunk_latency(training["checkpoint"], overrides, args.device),
        }
        print(f"[image study] {setting}: {result['settings'][setting]['latency_ms']:.1f} ms per chunk", flush=True)
    write()

    print(f"[image study] evaluating {len(STUDY_SETTINGS)} settings on {args.eval_episodes} episodes", flush=True)
    checkpoints = {s: result["trainings"][SETTINGS[s][0]]["checkpoint"] for s in STUDY_SETTINGS}
    commands = {s: study.eval_command(s, checkpoints[s], args.eval_episodes) for s in STUDY_SETTINGS}
    start = time.perf_counter()
    for setting, outcome in study.evaluate_all(commands, args.eval_episodes).items():
        result["settings"][setting].update(outcome)
    result["eval_wall_s"] = time.perf_counter() - start
    write()
    for setting, s in result["settings"].items():
        print(f"[image study] {setting}: {s['pc_success']:.0f}% success, avg max reward {s['avg_max_reward']:.3f}")


if __name__ == "__main__":
    main()
