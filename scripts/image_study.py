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

Train steps/s is read from lerobot-train's log: 1 / the median over its log intervals (the first left out) of
update + data-loading seconds per step; each run's wall time, start-up and save included, is recorded too.
The env renders its observations at gym-pusht's default 96x96 (LeRobot's PushtEnv does not pass its
observation_height/width to gym-pusht) and the policy reads the dataset's 96x96 features from its checkpoint;
--env.observation_height/width=96 makes the env config's declared features say the same.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version
from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.common.nfe import UnetCallCounter
from lerobot_flowpolicies.datasets.pusht_zarr import DEFAULT_REPO_ID, convert
from lerobot_flowpolicies.study.machine import describe_machine, git_revision, usable_cpu_cores
from lerobot_flowpolicies.study.settings import SETTINGS, TRAININGS, policy_flags
from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs/pusht_image_gpu.json"
RUNS = ("diffusion", "flow_unet")
STUDY_SETTINGS = ("diffusion_ddpm100", "diffusion_ddim10", "flow_unet_k10", "flow_unet_k1")
EVAL_SEED = 100_000
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy"}
TOY_TRAIN_FLAGS = ["--policy.down_dims=[16,32,64]", "--batch_size=4", "--num_workers=0"]
TOY_STEPS, TOY_EPISODES, TOY_EPISODE_LENGTH = 4, 3, 16
WARMUP_STEPS, TOY_WARMUP_STEPS = 40, 3


def console_script(name: str) -> str:
    """`name` beside this interpreter (a venv's bin), else on PATH (on the device: pip --target's bin)."""
    beside = Path(sys.executable).parent / name
    found = str(beside) if beside.exists() else shutil.which(name)
    if found is None:
        raise SystemExit(f"{name} is neither beside {sys.executable} nor on PATH")
    return found


def device_name(device: str) -> str:
    return torch.cuda.get_device_name(torch.device(device)) if device.startswith("cuda") else "cpu"


def run_logged(cmd: list[str], log: Path) -> float:
    """Run `cmd` with its output in `log`; its wall time in seconds. Exits with the log's tail if it fails."""
    start = time.perf_counter()
    with open(log, "w") as f:
        code = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=ENV, cwd=REPO).returncode
    if code != 0:
        raise SystemExit(f"{cmd[0]} failed (exit {code}):\n{log.read_text()[-3000:]}\nfull log: {log}")
    return time.perf_counter() - start


def train(run: str, name: str, steps: int, args: argparse.Namespace) -> dict:
    """`lerobot-train` of the study's training `run` on the image config for `steps` steps, saved once at the
    end, as `name` (its output folder and log); its speed and cost."""
    policy_type, overrides = TRAININGS[run]
    output_dir = args.work / f"train_{name}"
    shutil.rmtree(output_dir, ignore_errors=True)
    cmd = [
        console_script("lerobot-train"),
        f"--config_path={CONFIG}",
        f"--policy.type={policy_type}",
        *policy_flags(overrides),
        f"--dataset.repo_id={DEFAULT_REPO_ID}",
        f"--dataset.root={args.work / 'dataset'}",
        f"--policy.device={args.device}",
        *(TOY_TRAIN_FLAGS if args.toy else []),
        f"--steps={steps}",
        f"--save_freq={steps}",
        f"--log_freq={max(1, steps // 20)}",
        "--seed=1000",
        f"--output_dir={output_dir}",
    ]
    print(f"[image study] training {name}: {steps} steps", flush=True)
    log = args.out / f"train_{name}.log"
    wall = run_logged(cmd, log)
    logged = parse_train_log(log.read_text())
    step_s = statistics.median(r["update_s"] + r["data_s"] for r in logged[1:] or logged)
    return {
        "policy_type": policy_type,
        "steps": steps,
        "steps_per_s": 1 / step_s,
        "wall_s": wall,
        "final_loss": logged[-1]["loss"],
        "command": " ".join(cmd),
        "log": log.name,
        "checkpoint": str(output_dir / "checkpoints/last/pretrained_model"),
    }


def budgeted_steps(budget_s: float, warmup: dict) -> int:
    """Steps per run that fill an equal share of what the warm-up left of the budget: the share less a run's
    fixed cost (the warm-up's wall time less its steps), at the warm-up's steps/s."""
    step_s = 1 / warmup["steps_per_s"]
    fixed_s = warmup["wall_s"] - warmup["steps"] * step_s
    share_s = (budget_s - warmup["wall_s"]) / len(RUNS)
    return max(1, int((share_s - fixed_s) / step_s))


@torch.no_grad()
def chunk_latency(checkpoint: str, overrides: dict, device: str, calls: int = 5, warmup: int = 3) -> dict:
    """Median milliseconds of `predict_action_chunk` at batch 1 on `device` and the UNet calls it makes, for the
    checkpoint with `overrides` applied as lerobot-eval applies them. Inputs are random: speed does not depend
    on them."""
    cfg = PreTrainedConfig.from_pretrained(checkpoint, cli_overrides=[f"--{k}={v}" for k, v in overrides.items()])
    cfg.device = device
    policy = get_policy_class(cfg.type).from_pretrained(checkpoint, config=cfg).eval()
    unet_calls = UnetCallCounter(policy.diffusion.unet)
    obs = {key: torch.rand(1, cfg.n_obs_steps, *ft.shape, device=device) for key, ft in cfg.input_features.items()}
    times = []
    for _ in range(warmup + calls):
        unet_calls.reset()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        start = time.perf_counter()
        policy.predict_action_chunk(obs)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        times.append(1000 * (time.perf_counter() - start))
    return {"latency_ms": statistics.median(times[warmup:]), "latencies_ms": times[warmup:], "nfe": unet_calls.calls}


def eval_command(setting: str, checkpoint: str, args: argparse.Namespace) -> list[str]:
    return [
        console_script("lerobot-eval"),
        f"--policy.path={checkpoint}",
        *policy_flags(SETTINGS[setting][1]),
        f"--policy.device={args.device}",
        "--env.type=pusht",
        "--env.obs_type=pixels_agent_pos",
        "--env.observation_height=96",
        "--env.observation_width=96",
        f"--env.episode_length={TOY_EPISODE_LENGTH if args.toy else 300}",
        f"--eval.n_episodes={args.eval_episodes}",
        f"--eval.batch_size={args.eval_episodes}",
        "--eval.use_async_envs=false",
        f"--seed={EVAL_SEED}",
        f"--output_dir={args.work / f'eval_{setting}'}",
    ]


def evaluate_all(commands: dict[str, list[str]], args: argparse.Namespace) -> dict[str, dict]:
    """Run the settings' lerobot-eval commands at once (each with an equal share of the CPU cores), with their
    output gathered in --out/eval.log; each setting's outcomes from its eval_info.json."""
    env = {**ENV, "OMP_NUM_THREADS": str(max(1, usable_cpu_cores() // len(commands)))}
    for setting in commands:
        shutil.rmtree(args.work / f"eval_{setting}", ignore_errors=True)
    with ThreadPoolExecutor(len(commands)) as pool:
        runs = dict(
            zip(
                commands,
                pool.map(
                    lambda cmd: subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO),
                    commands.values(),
                ),
                strict=True,
            )
        )
    log = args.out / "eval.log"
    log.write_text("".join(f"==== {s}: {' '.join(commands[s])}\n{p.stdout}{p.stderr}\n" for s, p in runs.items()))
    failed = [s for s, p in runs.items() if p.returncode != 0]
    if failed:
        raise SystemExit(f"lerobot-eval failed for {failed}; see {log}")
    results = {}
    for setting in commands:
        info = json.loads((args.work / f"eval_{setting}" / "eval_info.json").read_text())
        metrics = info["per_task"][0]["metrics"]
        results[setting] = {
            "n_episodes": info["overall"]["n_episodes"],
            "env_seeds": [EVAL_SEED, EVAL_SEED + args.eval_episodes - 1],
            "pc_success": info["overall"]["pc_success"],
            "avg_max_reward": info["overall"]["avg_max_reward"],
            "successes": metrics["successes"],
            "max_rewards": metrics["max_rewards"],
            "eval_command": " ".join(commands[setting]),
        }
    return results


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

    result = {
        "study": "Push-T from images: diffusion (DDPM-100, DDIM-10) and flow_unet (K = 10, 1), one budget",
        "config": str(CONFIG.relative_to(REPO)),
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
        warmup = train("diffusion", "warmup", TOY_WARMUP_STEPS if args.toy else WARMUP_STEPS, args)
        result["warmup"] = warmup
        steps = budgeted_steps(args.time_budget_s, warmup)
    result["trainings"] = {}
    for run in RUNS:
        result["trainings"][run] = train(run, run, steps, args)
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
    commands = {s: eval_command(s, result["trainings"][SETTINGS[s][0]]["checkpoint"], args) for s in STUDY_SETTINGS}
    start = time.perf_counter()
    for setting, outcome in evaluate_all(commands, args).items():
        result["settings"][setting].update(outcome)
    result["eval_wall_s"] = time.perf_counter() - start
    write()
    for setting, s in result["settings"].items():
        print(f"[image study] {setting}: {s['pc_success']:.0f}% success, avg max reward {s['avg_max_reward']:.3f}")


if __name__ == "__main__":
    main()
