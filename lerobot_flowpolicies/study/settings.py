"""The Push-T study's training runs and evaluated settings, defined once for the runner, the benchmark
and the figures. Overrides are policy-config fields; `policy_flags` turns them into lerobot CLI flags."""

from pathlib import Path

# training run -> (policy type, config overrides); "{pairs}" is the reflow pairs table drawn from the
# flow_unet run's final checkpoint (`REFLOW_TEACHER`)
TRAININGS: dict[str, tuple[str, dict]] = {
    "diffusion": ("diffusion", {}),
    "regression_unet": ("regression_unet", {}),
    "flow_unet": ("flow_unet", {}),
    "flow_unet_reflow": ("flow_unet", {"reflow_pairs_path": "{pairs}", "num_inference_steps": 1}),
    "meanflow_unet": ("meanflow_unet", {}),
    "meanflow_unet_equal_wall": ("meanflow_unet", {}),
}
REFLOW_TEACHER = "flow_unet"
# runs trained for fewer steps than the budget, so that their training costs the wall time of the run named
# here at the full budget: steps = budget x (that run's step time / this run's), both from one benchmark
EQUAL_WALL: dict[str, tuple[str, str]] = {
    "meanflow_unet_equal_wall": ("diffusion_ddpm100", "meanflow_unet_k1"),
}
# evaluated setting -> (training run, eval-time config overrides of the same checkpoint)
SETTINGS: dict[str, tuple[str, dict]] = {
    "diffusion_ddpm100": ("diffusion", {"num_inference_steps": 100}),
    "diffusion_ddim10": ("diffusion", {"noise_scheduler_type": "DDIM", "num_inference_steps": 10}),
    "regression_unet": ("regression_unet", {}),
    "flow_unet_k1": ("flow_unet", {"num_inference_steps": 1}),
    "flow_unet_k2": ("flow_unet", {"num_inference_steps": 2}),
    "flow_unet_k10": ("flow_unet", {"num_inference_steps": 10}),
    # the prior noise's temperature (std) at sampling time: does a one-step policy gain from wider randomness,
    # does the ten-step one lose from narrower?
    "flow_unet_k1_temperature2": ("flow_unet", {"num_inference_steps": 1, "sampling_temperature": 2.0}),
    "flow_unet_k10_temperature0.5": ("flow_unet", {"num_inference_steps": 10, "sampling_temperature": 0.5}),
    "flow_unet_reflow_k1": ("flow_unet_reflow", {"num_inference_steps": 1}),
    "meanflow_unet_k1": ("meanflow_unet", {"num_inference_steps": 1}),
    "meanflow_unet_equal_wall_k1": ("meanflow_unet_equal_wall", {"num_inference_steps": 1}),
}


def nfe(setting: str) -> int:
    """Network calls per action chunk of `setting`: its `num_inference_steps`, else 1 (regression)."""
    return SETTINGS[setting][1].get("num_inference_steps", 1)


def policy_flags(overrides: dict) -> list[str]:
    """{"num_inference_steps": 1} -> ["--policy.num_inference_steps=1"]."""
    return [f"--policy.{key}={value}" for key, value in overrides.items()]


def checkpoint(work_dir: Path, run: str, step: int) -> Path:
    """The pretrained_model folder lerobot-train saved for `run` at `step` under `work_dir`."""
    return work_dir / run / "checkpoints" / f"{step:06d}" / "pretrained_model"


def run_steps(run: str, budget: int, benchmark: dict) -> int:
    """The training steps of `run`: the budget, or for an `EQUAL_WALL` run the budget scaled by the
    benchmark's (report/results/benchmark_cpu.json) train step times, to the nearest 100."""
    if run not in EQUAL_WALL:
        return budget
    reference, own = EQUAL_WALL[run]
    step_s = {row["setting"]: row["train_step_s"] for row in benchmark["rows"]}
    if reference not in step_s or own not in step_s:
        raise ValueError(f"{run} needs the step times of {reference} and {own}: run scripts/benchmark_policies.py")
    return round(budget * step_s[reference] / step_s[own] / 100) * 100
