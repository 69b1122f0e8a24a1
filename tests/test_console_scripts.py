"""The real `lerobot-train` / `lerobot-eval` console scripts, in subprocesses, with no discovery flags."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, TINY_REPO_ID, TORCH_THREADS, tiny_train_args
from safetensors import safe_open

from lerobot_flowpolicies.registry import POLICY_TYPES
from lerobot_flowpolicies.study.evaluation import lerobot_eval_command, read_eval_result

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy", "OMP_NUM_THREADS": str(TORCH_THREADS)}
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
    assert str(sorted(POLICY_TYPES)) in out


def train_tiny(policy_type: str, root: Path, out: Path, *extra: str, images: bool = False, steps: int = 4) -> Path:
    args = tiny_train_args(policy_type, root, out, steps=steps, batch_size=8, save_freq=steps, images=images)
    run(str(BIN / "lerobot-train"), *args, *extra)
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == policy_type
    return checkpoint


def eval_one_episode(checkpoint: Path, out: Path, *extra: str, obs_type: str = "environment_state_agent_pos") -> dict:
    cmd = lerobot_eval_command(
        BIN / "lerobot-eval", checkpoint, out, 1, flags=extra, obs_type=obs_type, episode_length=16
    )
    run(*cmd)
    return read_eval_result(out)


# evaluation flags that keep the one-episode check fast; every other registered type evaluates as configured
FAST_EVAL = {"flow_unet": ("--policy.num_inference_steps=1",), "shortcut_unet": ("--policy.num_inference_steps=2",)}


@pytest.mark.parametrize("policy_type", [*POLICY_TYPES, "diffusion"])
def test_train_then_eval(policy_type, tiny_pusht, tmp_path):
    """Every registered type (and LeRobot's diffusion) trains with lerobot-train and evaluates with lerobot-eval."""
    teacher_field = POLICY_TYPES[policy_type].teacher_field if policy_type in POLICY_TYPES else None
    extra = ()
    if teacher_field is not None:
        extra = (f"--policy.{teacher_field}={train_tiny('flow_unet', tiny_pusht.root, tmp_path / 'teacher')}",)
    checkpoint = train_tiny(policy_type, tiny_pusht.root, tmp_path / "train", *extra)
    eval_flags = FAST_EVAL.get(policy_type, ("--policy.num_inference_steps=2",) if policy_type == "diffusion" else ())
    overall = eval_one_episode(checkpoint, tmp_path / "eval", *eval_flags)
    assert overall["n_episodes"] == 1 and 0.0 <= overall["avg_max_reward"] <= 1.0


@pytest.mark.parametrize("policy_type", ["regression_unet", "flow_unet", "meanflow_unet", "diffusion"])
def test_the_image_path_trains_and_evaluates_from_pixels(policy_type, tiny_pusht_images, tmp_path):
    """The image config (ResNet18 from scratch, 84x84 crops) on a dataset with lerobot/pusht's features, at toy
    size on the CPU, evaluated on what `--env.obs_type=pixels_agent_pos` gives the policy."""
    data_features = {k for k in tiny_pusht_images.meta.features if k.startswith(("observation", "action"))}
    assert data_features == {"observation.image", "observation.state", "action"}
    checkpoint = train_tiny(
        policy_type, tiny_pusht_images.root, tmp_path / "train", "--policy.down_dims=[16,32,64]", images=True, steps=2
    )
    config = json.loads((checkpoint / "config.json").read_text())
    assert set(config["input_features"]) == {"observation.image", "observation.state"}
    assert config["input_features"]["observation.image"]["shape"] == [3, 96, 96]
    flags = ("--policy.num_inference_steps=2",) if policy_type in ("diffusion", "flow_unet") else ()
    overall = eval_one_episode(checkpoint, tmp_path / "eval", *flags, obs_type="pixels_agent_pos")
    assert overall["n_episodes"] == 1 and 0.0 <= overall["avg_max_reward"] <= 1.0
    if policy_type == "flow_unet":  # on the keypoint env, the error names what is missing and the env that has it
        assert_wrong_env_names_the_fix(
            checkpoint, tmp_path / "wrong", "environment_state_agent_pos", "pixels_agent_pos"
        )


def assert_wrong_env_names_the_fix(checkpoint: Path, out: Path, wrong: str, right: str) -> None:
    cmd = lerobot_eval_command(BIN / "lerobot-eval", checkpoint, out, 1, obs_type=wrong, episode_length=4)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=300, cwd=REPO)
    assert proc.returncode != 0
    error = next(line for line in proc.stderr.splitlines() if "MissingObservationError: " in line)
    assert error.endswith(f"on Push-T, evaluate it with --env.obs_type={right}"), error
    assert "KeyError: 'observation" not in proc.stderr  # not LeRobot's own KeyError from inside its code


def test_a_keypoint_policy_on_the_pixel_env_names_the_observations_it_needs(tmp_path):
    shipped = REPO / "report/checkpoints/flow_unet"
    assert_wrong_env_names_the_fix(shipped, tmp_path, "pixels_agent_pos", "environment_state_agent_pos")


@pytest.mark.parametrize("policy_type", ["regression_unet", "flow_unet", "meanflow_unet"])
def test_push_to_hub_publishes_a_checkpoint_that_loads_and_acts_bit_for_bit(policy_type, tiny_pusht, tmp_path):
    """`lerobot-train --policy.push_to_hub=true`, with the Hub replaced by a folder at its upload call
    (tests/offline_hub.py): the folder holds the Hub layout and this plugin's model card, `lerobot-eval` loads
    it, and its actions equal the trained checkpoint's."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from torch.utils.data import default_collate

    repo_id = f"someone/pusht_tiny_{policy_type}"
    args = tiny_train_args(policy_type, tiny_pusht.root, tmp_path / "train", steps=4, batch_size=8, save_freq=4)
    hub = tmp_path / "hub"
    run(
        sys.executable,
        str(REPO / "tests/offline_hub.py"),
        str(hub),
        "lerobot-train",
        *args,
        "--policy.push_to_hub=true",
        f"--policy.repo_id={repo_id}",
    )
    pushed = hub / repo_id
    names = {p.name for p in pushed.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "README.md"} <= names
    assert {"policy_preprocessor.json", "policy_postprocessor.json"} <= names
    card = (pushed / "README.md").read_text()
    for expected in (
        f"# `{policy_type}` policy for LeRobot",
        "pip install lerobot_policy_flowpolicies",
        f"lerobot-eval --policy.path={repo_id} --env.type=pusht --env.obs_type=environment_state_agent_pos",
        f"Dataset: `{TINY_REPO_ID}` (3 episodes",
        "Steps: 4, batch size 8",
        "lerobot-train --config_path=train_config.json",
        "No evaluation results are recorded",
    ):
        assert expected in card, expected
    assert eval_one_episode(pushed, tmp_path / "eval")["n_episodes"] == 1

    trained = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    dataset = LeRobotDataset(TINY_REPO_ID, root=tiny_pusht.root)
    observation = {k: v for k, v in default_collate([dataset[40]]).items() if k.startswith("observation")}
    actions = []
    for folder in (trained, pushed):
        policy = get_policy_class(policy_type).from_pretrained(folder).eval()
        pre, post = make_pre_post_processors(policy.config, pretrained_path=str(folder))
        torch.manual_seed(0)
        actions.append(post(policy.select_action(pre(dict(observation)))))
    assert torch.equal(*actions)


def test_a_bad_value_in_a_checkpoint_is_the_last_line_lerobot_eval_prints(tmp_path):
    from policy_helpers import tiny_policy

    checkpoint = tmp_path / "checkpoint"
    tiny_policy("flow_unet").save_pretrained(checkpoint)
    config = json.loads((checkpoint / "config.json").read_text())
    (checkpoint / "config.json").write_text(json.dumps(config | {"num_inference_steps": 0}))
    proc = subprocess.run(
        [str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=pusht", "--eval.n_episodes=1"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
        cwd=REPO,
    )
    assert proc.returncode != 0
    assert "num_inference_steps must be >= 1, got 0" in proc.stderr.strip().splitlines()[-1]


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


def draw_tiny_pairs(teacher: Path, tiny_pusht, pairs: Path) -> Path:
    """The reflow pairs table of `teacher` on the tiny dataset: 2 pairs per frame, 2 teacher steps each."""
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
    return pairs


def test_reflow_pairs_from_lerobots_diffusion_are_its_ddim_samples_from_the_tables_noise(tiny_pusht, tmp_path):
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
    from lerobot.policies.factory import make_pre_post_processors
    from policy_helpers import tiny_policy
    from torch.utils.data import default_collate

    from lerobot_flowpolicies.common.reflow_pairs import load_reflow_pairs, pairs_metadata
    from lerobot_flowpolicies.flow_unet.draw_reflow_pairs import load_pair_teacher

    teacher = train_tiny("diffusion", tiny_pusht.root, tmp_path / "teacher")
    pairs = draw_tiny_pairs(teacher, tiny_pusht, tmp_path / "pairs.safetensors")
    noise, action = load_reflow_pairs(pairs)
    assert noise.shape == action.shape == (tiny_pusht.num_frames, 2, 16, 2)
    assert pairs_metadata(pairs)["teacher_type"] == "diffusion"
    config = PreTrainedConfig.from_pretrained(teacher)
    assert config.noise_scheduler_type == "DDPM"  # as trained: the table is drawn with DDIM all the same
    config.noise_scheduler_type, config.num_inference_steps = "DDIM", 2
    ddim = DiffusionPolicy.from_pretrained(teacher, config=config).eval().diffusion
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(teacher))
    dataset = LeRobotDataset(
        tiny_pusht.repo_id, root=tiny_pusht.root, delta_timestamps=resolve_delta_timestamps(config, tiny_pusht.meta)
    )
    for i in (0, tiny_pusht.num_frames - 1):
        with torch.no_grad():
            cond = ddim._prepare_global_conditioning(preprocessor(default_collate([dataset[i]])))
            expected = ddim.conditional_sample(2, global_cond=cond.expand(2, -1), noise=noise[i])
        torch.testing.assert_close(action[i], expected, rtol=1e-4, atol=1e-5)
    assert not torch.allclose(action, noise)
    tiny_policy("regression_unet").save_pretrained(tmp_path / "regression")
    with pytest.raises(TypeError, match="'regression_unet' policy; a reflow teacher is flow_unet or diffusion"):
        load_pair_teacher(tmp_path / "regression", 2)


def test_reflow_pairs_hold_the_teachers_solution_for_each_frame_and_train_a_student(tiny_pusht, tmp_path):
    import torch
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors
    from torch.utils.data import default_collate

    from lerobot_flowpolicies.common.reflow_pairs import load_reflow_pairs
    from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetPolicy

    teacher = train_tiny("flow_unet", tiny_pusht.root, tmp_path / "teacher", "--seed=7")  # the students': 1000
    pairs = draw_tiny_pairs(teacher, tiny_pusht, tmp_path / "pairs.safetensors")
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
            cond = policy.diffusion.encode_observations(preprocessor(default_collate([dataset[i]])))
            expected = policy.diffusion.conditional_sample(2, global_cond=cond.expand(2, -1), noise=noise[i])
        torch.testing.assert_close(action[i], expected, rtol=1e-4, atol=1e-5)
    student = train_tiny(
        "flow_unet",
        tiny_pusht.root,
        tmp_path / "student",
        f"--policy.reflow_pairs_path={pairs}",
        "--policy.num_inference_steps=1",
    )
    # warm-started as Liu et al. do (LeRobot's pretrained_path): the student begins at the teacher's weights,
    # which the few warm-up steps barely move; the cold student's are its own seed's
    warm = train_tiny(
        "flow_unet",
        tiny_pusht.root,
        tmp_path / "warm",
        f"--policy.reflow_pairs_path={pairs}",
        f"--policy.pretrained_path={teacher}",
        "--policy.num_inference_steps=1",
    )
    with (
        safe_open(teacher / "model.safetensors", "pt") as t,
        safe_open(warm / "model.safetensors", "pt") as w,
        safe_open(student / "model.safetensors", "pt") as s,
    ):
        names = t.keys()
        drift = max(float((w.get_tensor(k) - t.get_tensor(k)).abs().max()) for k in names)
        cold = max(float((s.get_tensor(k) - t.get_tensor(k)).abs().max()) for k in names)
    assert drift < 1e-3 < cold
    pairs.unlink()  # evaluating (as on another machine, or from the Hub) never needs the table
    assert eval_one_episode(student, tmp_path / "eval")["n_episodes"] == 1
