"""The Push-T study's training runs and evaluated settings, defined once for the runner, the benchmark
and the figures. Overrides are policy-config fields; `policy_flags` turns them into lerobot CLI flags."""

from pathlib import Path

# training run -> (policy type, config overrides); "{teacher}" is the flow_unet run's final checkpoint
TRAININGS: dict[str, tuple[str, dict]] = {
    "diffusion": ("diffusion", {}),
    "regression_unet": ("regression_unet", {}),
    "flow_unet": ("flow_unet", {}),
    "flow_unet_reflow": ("flow_unet", {"reflow_teacher_path": "{teacher}", "num_inference_steps": 1}),
    "meanflow_unet": ("meanflow_unet", {}),
}
# evaluated setting -> (training run, eval-time config overrides of the same checkpoint)
SETTINGS: dict[str, tuple[str, dict]] = {
    "diffusion_ddpm100": ("diffusion", {"num_inference_steps": 100}),
    "diffusion_ddim10": ("diffusion", {"noise_scheduler_type": "DDIM", "num_inference_steps": 10}),
    "regression_unet": ("regression_unet", {}),
    "flow_unet_k1": ("flow_unet", {"num_inference_steps": 1}),
    "flow_unet_k2": ("flow_unet", {"num_inference_steps": 2}),
    "flow_unet_k10": ("flow_unet", {"num_inference_steps": 10}),
    "flow_unet_reflow_k1": ("flow_unet_reflow", {"num_inference_steps": 1}),
    "meanflow_unet_k1": ("meanflow_unet", {"num_inference_steps": 1}),
}


def policy_flags(overrides: dict) -> list[str]:
    """{"num_inference_steps": 1} -> ["--policy.num_inference_steps=1"]."""
    return [f"--policy.{key}={value}" for key, value in overrides.items()]


def checkpoint(work_dir: Path, run: str, step: int) -> Path:
    """The pretrained_model folder lerobot-train saved for `run` at `step` under `work_dir`."""
    return work_dir / run / "checkpoints" / f"{step:06d}" / "pretrained_model"
