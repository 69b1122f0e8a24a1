"""The real `lerobot-train` / `lerobot-eval` console scripts, in subprocesses, with no discovery flags."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, tiny_train_args
from safetensors import safe_open

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy", "OMP_NUM_THREADS": "2"}
pytestmark = pytest.mark.slow


def run(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run(args, capture_output=True, text=True, env=ENV, timeout=timeout, cwd=REPO)
    assert proc.returncode == 0, f"{args[0]} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def test_lerobot_discovers_the_plugin_by_itself():
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins as r; r(); "
        "import sys; assert 'lerobot_flowpolicies' in sys.modules; "
        "from lerobot.configs.policies import PreTrainedConfig as C; "
        "print(sorted(t for t in C.get_known_choices() if t.endswith('_unet')))"
    )
    out = run(sys.executable, "-c", code).stdout
    assert "['flow_unet', 'meanflow_unet', 'regression_unet']" in out


def train_tiny(policy_type: str, root: Path, out: Path, *extra: str) -> Path:
    run(
        str(BIN / "lerobot-train"), *tiny_train_args(policy_type, root, out, steps=4, batch_size=8, save_freq=4), *extra
    )
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == policy_type
    return checkpoint


def eval_one_episode(checkpoint: Path, out: Path, *extra: str) -> dict:
    run(
        str(BIN / "lerobot-eval"),
        f"--policy.path={checkpoint}",
        "--env.type=pusht",
        "--env.obs_type=environment_state_agent_pos",
        "--env.episode_length=16",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--eval.use_async_envs=false",
        f"--output_dir={out}",
        *extra,
    )
    return json.loads((out / "eval_info.json").read_text())["overall"]


@pytest.mark.parametrize(
    "policy_type,eval_flags",
    [
        ("regression_unet", ()),
        ("flow_unet", ("--policy.num_inference_steps=1",)),
        ("meanflow_unet", ()),
        ("diffusion", ("--policy.num_inference_steps=2",)),
    ],
)
def test_train_then_eval(policy_type, eval_flags, tiny_pusht, tmp_path):
    checkpoint = train_tiny(policy_type, tiny_pusht.root, tmp_path / "train")
    overall = eval_one_episode(checkpoint, tmp_path / "eval", *eval_flags)
    assert overall["n_episodes"] == 1 and 0.0 <= overall["avg_max_reward"] <= 1.0


def test_reflow_trains_from_a_flow_checkpoint_and_evaluates(tiny_pusht, tmp_path):
    teacher = train_tiny("flow_unet", tiny_pusht.root, tmp_path / "teacher")
    student = train_tiny(
        "flow_unet",
        tiny_pusht.root,
        tmp_path / "student",
        f"--policy.reflow_teacher_path={teacher}",
        "--policy.reflow_teacher_steps=2",
        "--policy.num_inference_steps=1",
    )
    # the teacher is not part of the student's checkpoint: both hold the same tensors
    with (
        safe_open(student / "model.safetensors", "pt") as s,
        safe_open(teacher / "model.safetensors", "pt") as t,
    ):
        assert set(s.keys()) == set(t.keys())
    overall = eval_one_episode(student, tmp_path / "eval")
    assert overall["n_episodes"] == 1
