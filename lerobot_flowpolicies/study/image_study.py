"""The image tier of the Push-T study: LeRobot's `diffusion` and our `flow_unet` trained with `lerobot-train` on
images (the Diffusion Policy paper's configuration, configs/pusht_image_gpu.json), timed, and evaluated with
`lerobot-eval` from pixels; `scripts/image_study.py` is its command line and says what a run does.

Train steps/s is read from lerobot-train's log: 1 / the median over its log intervals (the first left out) of
update + data-loading seconds per step; each run's wall time, start-up and save included, is recorded too.
The env renders its observations at gym-pusht's default 96x96 (LeRobot's PushtEnv does not pass its
observation_height/width to gym-pusht) and the policy reads the dataset's 96x96 features from its checkpoint;
--env.observation_height/width=96 makes the env config's declared features say the same.
"""

import os
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import torch

from lerobot_flowpolicies.common.nfe import UnetCallCounter
from lerobot_flowpolicies.datasets.pusht_zarr import DEFAULT_REPO_ID
from lerobot_flowpolicies.study.evaluation import lerobot_eval_command, load_policy, read_eval_result
from lerobot_flowpolicies.study.logged_run import run_logged
from lerobot_flowpolicies.study.machine import usable_cpu_cores
from lerobot_flowpolicies.study.settings import SETTINGS, TRAININGS, policy_flags
from lerobot_flowpolicies.study.train import parse_train_log

CONFIG = "configs/pusht_image_gpu.json"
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
    policy, _, _ = load_policy(checkpoint, overrides, device=device)
    cfg = policy.config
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


@dataclass
class ImageStudy:
    """One run of the image study: `work` holds the dataset and checkpoints, `out` the logs (and the JSON the
    command line writes); `toy` trains and evaluates at toy size."""

    repo: Path
    work: Path
    out: Path
    device: str
    toy: bool = False

    def train(self, run: str, name: str, steps: int) -> dict:
        """`lerobot-train` of the study's training `run` on the image config for `steps` steps, saved once at the
        end, as `name` (its output folder and log); its speed and cost."""
        policy_type, overrides = TRAININGS[run]
        output_dir = self.work / f"train_{name}"
        shutil.rmtree(output_dir, ignore_errors=True)
        cmd = [
            console_script("lerobot-train"),
            f"--config_path={self.repo / CONFIG}",
            f"--policy.type={policy_type}",
            *policy_flags(overrides),
            f"--dataset.repo_id={DEFAULT_REPO_ID}",
            f"--dataset.root={self.work / 'dataset'}",
            f"--policy.device={self.device}",
            *(TOY_TRAIN_FLAGS if self.toy else []),
            f"--steps={steps}",
            f"--save_freq={steps}",
            f"--log_freq={max(1, steps // 20)}",
            "--seed=1000",
            f"--output_dir={output_dir}",
        ]
        print(f"[image study] training {name}: {steps} steps", flush=True)
        log = self.out / f"train_{name}.log"
        wall = run_logged(cmd, log, self.repo, ENV)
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

    def eval_command(self, setting: str, checkpoint: str, n_episodes: int) -> list[str]:
        return lerobot_eval_command(
            console_script("lerobot-eval"),
            checkpoint,
            self.work / f"eval_{setting}",
            n_episodes,
            flags=[
                *policy_flags(SETTINGS[setting][1]),
                f"--policy.device={self.device}",
                "--env.observation_height=96",
                "--env.observation_width=96",
            ],
            obs_type="pixels_agent_pos",
            seed=EVAL_SEED,
            episode_length=TOY_EPISODE_LENGTH if self.toy else 300,
        )

    def evaluate_all(self, commands: dict[str, list[str]], n_episodes: int) -> dict[str, dict]:
        """Run the settings' lerobot-eval commands at once (each with an equal share of the CPU cores), with their
        output gathered in `out`/eval.log; each setting's outcomes from its eval_info.json."""
        env = {**ENV, "OMP_NUM_THREADS": str(max(1, usable_cpu_cores() // len(commands)))}
        for setting in commands:
            shutil.rmtree(self.work / f"eval_{setting}", ignore_errors=True)

        def run(cmd: list[str]) -> subprocess.CompletedProcess:
            return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=self.repo)

        with ThreadPoolExecutor(len(commands)) as pool:
            runs = dict(zip(commands, pool.map(run, commands.values()), strict=True))
        log = self.out / "eval.log"
        log.write_text("".join(f"==== {s}: {' '.join(commands[s])}\n{p.stdout}{p.stderr}\n" for s, p in runs.items()))
        failed = [s for s, p in runs.items() if p.returncode != 0]
        if failed:
            raise SystemExit(f"lerobot-eval failed for {failed}; see {log}")
        results = {}
        for setting in commands:
            outcome = read_eval_result(self.work / f"eval_{setting}")
            results[setting] = {
                "n_episodes": outcome["n_episodes"],
                "env_seeds": [EVAL_SEED, EVAL_SEED + n_episodes - 1],
                "pc_success": outcome["pc_success"],
                "avg_max_reward": outcome["avg_max_reward"],
                "successes": outcome["successes"],
                "max_rewards": outcome["max_rewards"],
                "eval_command": " ".join(commands[setting]),
            }
        return results
