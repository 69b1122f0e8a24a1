"""The multi-process path on 2 CPU processes (torchrun + accelerate over gloo), and resuming a killed run.

`accelerate launch` starts several CPU processes only through MPI (`mpirun`), which this machine lacks;
torchrun sets the same rank variables, from which LeRobot's Accelerator builds the same DDP setup.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import REPO, tiny_train_args
from lerobot.policies.factory import get_policy_class
from safetensors.torch import load_file

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "SDL_VIDEODRIVER": "dummy"}
TORCHRUN = [str(BIN / "torchrun"), "--standalone", "--nproc_per_node=2"]
pytestmark = pytest.mark.slow


def torchrun(*args: str) -> str:
    """Run `TORCHRUN args` in a process group of its own and return its output; fail with the output's tail if it
    exits non-zero, or if it runs past 300 s, after killing the whole group (torchrun and its workers)."""
    proc = subprocess.Popen(
        [*TORCHRUN, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        cwd=REPO,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail(f"torchrun ran past 300 s:\n{stdout[-3000:]}{stderr[-3000:]}")
    assert proc.returncode == 0, stdout[-3000:] + stderr[-3000:]
    return stdout + stderr


def ddp_train(tiny_pusht, out: Path, policy_type: str, *extra: str) -> dict:
    torchrun(
        str(REPO / "tests/ddp_worker.py"),
        "--dataset-root",
        str(tiny_pusht.root),
        "--policy-type",
        policy_type,
        "--out",
        str(out),
        *extra,
    )
    return json.loads((out / "ddp_report.json").read_text())


@pytest.fixture(scope="module")
def flow_teacher(tiny_pusht, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("teacher")
    ddp_train(tiny_pusht, out, "flow_unet")
    return out


@pytest.mark.parametrize(
    "policy_type,reflow",
    [("regression_unet", False), ("flow_unet", False), ("flow_unet", True), ("meanflow_unet", False)],
)
def test_ddp_two_processes_keep_identical_weights(policy_type, reflow, tiny_pusht, tmp_path, request):
    extra = ("--reflow-teacher", str(request.getfixturevalue("flow_teacher"))) if reflow else ()
    report = ddp_train(tiny_pusht, tmp_path, policy_type, *extra)
    assert report["world_size"] == 2 and report["wrapped"] == "DistributedDataParallel", report
    assert report["max_rank_difference"] == 0.0 and report["changed_from_init"] > 0.0
    assert not report["teacher_wrapped"]
    # the checkpoint, saved once by the main process, loads in a single process and acts
    policy = get_policy_class(policy_type).from_pretrained(tmp_path)
    obs = {"observation.state": torch.zeros(1, 2), "observation.environment_state": torch.zeros(1, 16)}
    assert policy.select_action(obs).shape == (1, 2)


def _train_cmd(policy_type: str, root: Path, out: Path, steps: int, *extra: str) -> list[str]:
    return [
        str(BIN / "lerobot-train"),
        *tiny_train_args(policy_type, root, out, steps, batch_size=4, save_freq=10),
        *extra,
    ]


@pytest.mark.parametrize(
    "policy_type,reflow",
    [("regression_unet", False), ("flow_unet", False), ("flow_unet", True), ("meanflow_unet", False)],
)
def test_killed_training_resumes_from_its_checkpoint(policy_type, reflow, tiny_pusht, tmp_path, request):
    extra = (
        (
            f"--policy.reflow_teacher_path={request.getfixturevalue('flow_teacher')}",
            "--policy.reflow_teacher_steps=2",
        )
        if reflow
        else ()
    )
    out, steps = tmp_path / "run", 40
    proc = subprocess.Popen(
        _train_cmd(policy_type, tiny_pusht.root, out, steps, *extra),
        env=ENV,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    first, last = out / "checkpoints" / "000010", out / "checkpoints" / "last"
    deadline = time.time() + 240
    while (  # LeRobot points `last` at a checkpoint once it is complete
        not (last / "training_state" / "training_step.json").exists() and proc.poll() is None and time.time() < deadline
    ):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert first.is_dir() and not (out / "checkpoints" / f"{steps:06d}").exists(), "not killed between checkpoints"
    killed_at = max(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())

    resume = [
        str(BIN / "lerobot-train"),
        "--resume=true",
        f"--config_path={out / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
    ]
    done = subprocess.run(resume, capture_output=True, text=True, env=ENV, timeout=300, cwd=REPO)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    final = out / "checkpoints" / f"{steps:06d}"
    state = final / "training_state"
    assert json.loads((state / "training_step.json").read_text())["step"] == steps
    assert json.loads((state / "scheduler_state.json").read_text())["last_epoch"] == steps
    optimizer_steps = {
        float(v) for k, v in load_file(state / "optimizer_state.safetensors").items() if k.endswith("/step")
    }
    assert optimizer_steps == {float(steps)}, f"Adam restarted: steps {optimizer_steps} after a kill at {killed_at}"
    config = json.loads((final / "pretrained_model" / "config.json").read_text())
    assert config["type"] == policy_type and (config.get("reflow_teacher_path") is not None) == reflow


def test_lerobot_train_on_two_cpu_processes(tiny_pusht, tmp_path):
    out = tmp_path / "run"
    output = torchrun(*_train_cmd("meanflow_unet", tiny_pusht.root, out, 10))
    assert "Effective batch size: 4 x 2 = 8" in output
    policy = get_policy_class("meanflow_unet").from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    obs = {"observation.state": torch.zeros(1, 2), "observation.environment_state": torch.zeros(1, 16)}
    assert policy.select_action(obs).shape == (1, 2)
