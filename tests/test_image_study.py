"""scripts/image_study.py at toy size on the CPU, on the device run's path: a time budget sized by a warm-up run,
both policies trained, every setting timed and evaluated, one JSON and a few logs."""

import json
import os
import subprocess
import sys

import pytest
from conftest import REPO, TORCH_THREADS

pytestmark = pytest.mark.slow
NFE = {"diffusion_ddpm100": 100, "diffusion_ddim10": 10, "flow_unet_k10": 10, "flow_unet_k1": 1}


def test_the_toy_image_study_trains_times_and_evaluates_every_setting(pusht_zarr, tmp_path):
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        str(REPO / "scripts/image_study.py"),
        "--toy",
        "--device=cpu",
        f"--zarr={pusht_zarr}",
        f"--out={out}",
        f"--work={tmp_path / 'work'}",
        "--time-budget-s=60",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": str(TORCH_THREADS)}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=800, cwd=REPO)
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"

    result = json.loads((out / "image_study.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == [
        "eval.log",
        "image_study.json",
        "train_diffusion.log",
        "train_flow_unet.log",
        "train_warmup.log",
    ]
    assert result["toy"] and result["device"] == "cpu" and result["dataset"]["episodes"] == 3
    trainings = result["trainings"]
    assert set(trainings) == {"diffusion", "flow_unet"}
    assert trainings["diffusion"]["steps"] == trainings["flow_unet"]["steps"] >= 1
    assert result["warmup"]["steps_per_s"] > 0
    assert set(result["settings"]) == set(NFE)
    for name, setting in result["settings"].items():
        assert setting["n_episodes"] == 1 == len(setting["successes"]) == len(setting["max_rewards"]), name
        assert 0 <= setting["avg_max_reward"] <= 1, name
        assert setting["steps_per_s"] > 0 and setting["latency_ms"] > 0, name
        assert setting["nfe"] == NFE[name], name
