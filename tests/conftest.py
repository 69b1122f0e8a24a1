import importlib.util
import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import pytest
import torch

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types, as LeRobot's start-up does)
from lerobot_flowpolicies.study.machine import describe_machine

TORCH_THREADS = 1  # every test's torch threads, on any machine (the suite runs one worker per core)
torch.set_num_threads(TORCH_THREADS)
MACHINE = describe_machine(TORCH_THREADS)

REPO = Path(__file__).resolve().parents[1]
PUSHT_ZARR = Path(os.environ.get("PUSHT_ZARR", REPO.parent / "shared/data/pusht/pusht_cchi_v7_replay.zarr"))
TINY_REPO_ID = "flowpolicies/pusht_tiny"
TINY_IMAGES_REPO_ID = "flowpolicies/pusht_images_tiny"


def load_script(name: str):
    """scripts/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(name, REPO / f"scripts/{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pytest_report_header(config) -> str:
    return f"machine: {MACHINE}"


@pytest.fixture(scope="session")
def pusht_zarr() -> Path:
    if not PUSHT_ZARR.exists():
        pytest.skip(f"Push-T zarr not found at {PUSHT_ZARR} (set PUSHT_ZARR)")
    return PUSHT_ZARR


@pytest.fixture(scope="session")
def tiny_pusht(tmp_path_factory, pusht_zarr):
    """The first 3 recorded episodes as a keypoint-only LeRobotDataset."""
    from lerobot_flowpolicies.datasets.pusht_zarr import convert

    root = tmp_path_factory.mktemp("datasets") / "pusht_tiny"
    return convert(pusht_zarr, TINY_REPO_ID, root, with_images=False, max_episodes=3)


@pytest.fixture(scope="session")
def tiny_pusht_images(tmp_path_factory, pusht_zarr):
    """The first 3 recorded episodes with images, as LeRobot's lerobot/pusht holds them."""
    from lerobot_flowpolicies.datasets.pusht_zarr import convert

    root = tmp_path_factory.mktemp("datasets") / "pusht_images_tiny"
    return convert(pusht_zarr, TINY_IMAGES_REPO_ID, root, with_images=True, max_episodes=3)


def tiny_train_args(
    policy_type: str, root: Path, out: Path, steps: int, batch_size: int, save_freq: int, images: bool = False
) -> list[str]:
    """`lerobot-train` arguments for a tiny run of the keypoint config (or the image config, on the CPU) on the
    tiny dataset."""
    config = "pusht_image_gpu.json" if images else "pusht_keypoints_cpu.json"
    device = ["--policy.device=cpu", "--num_workers=0"] if images else []
    return [
        f"--config_path={REPO / 'configs' / config}",
        *device,
        f"--policy.type={policy_type}",
        f"--dataset.repo_id={TINY_IMAGES_REPO_ID if images else TINY_REPO_ID}",
        f"--dataset.root={root}",
        "--policy.down_dims=[16,32,64]",
        f"--steps={steps}",
        f"--batch_size={batch_size}",
        f"--save_freq={save_freq}",
        "--log_freq=2",
        f"--output_dir={out}",
    ]
