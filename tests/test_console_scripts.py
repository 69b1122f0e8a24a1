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


def test_reflow_pairs_hold_the_teachers_solution_for_each_frame_and_train_a_student(tiny_pusht, tmp_path):
    import torch
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors
    from torch.utils.data import default_collate

    from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetPolicy
    from lerobot_flowpolicies.flow_unet.reflow_pairs import load_reflow_pairs

    teacher = train_tiny("flow_unet", tiny_pusht.root, tmp_path / "teacher")
    pairs = tmp_path / "pairs.safetensors"
    run(
        str(BIN / "lerobot-flowpolicies-reflow-pairs"),
        f"--teacher={teacher}",
        f"--repo-id={tiny_pusht.repo_id}",
        f"--root={tiny_pusht.root}",
        f"--output={pairs}",
        "--pairs-per-frame=2",
        "--num-steps=2",
        "--batch-size=64",
    )
    noise, action = load_reflow_pairs(pairs)
    assert noise.shape == action.shape == (tiny_pusht.num_frames, 2, 16, 2)
    # frame i's pairs: the teacher's 2-step solution from each noise chunk, for frame i's observation window
    policy = FlowUnetPolicy.from_pretrained(teacher).eval()
    policy.config.num_inference_steps = 2
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(teacher))
    dataset = LeRobotDataset(
        tiny_pusht.repo_id,
        root=tiny_pusht.root,
        delta_timestamps=resolve_delta_timestamps(policy.config, tiny_pusht.meta),
    )
    for i in (0, 57, tiny_pusht.num_frames - 1):
        with torch.no_grad():
            cond = policy.diffusion._prepare_global_conditioning(preprocessor(default_collate([dataset[i]])))
            expected = policy.diffusion.conditional_sample(2, global_cond=cond.expand(2, -1), noise=noise[i])
        torch.testing.assert_close(action[i], expected, rtol=1e-4, atol=1e-5)
    student = train_tiny(
        "flow_unet",
        tiny_pusht.root,
        tmp_path / "student",
        f"--policy.reflow_pairs_path={pairs}",
        "--policy.num_inference_steps=1",
    )
    assert eval_one_episode(student, tmp_path / "eval")["n_episodes"] == 1
