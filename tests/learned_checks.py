"""The tests that train a tiny policy and then assert what it learned, as functions of a seed.

Each `measure_*` trains from `seed` and returns the quantities its test bounds (and the trained policy, for the
test's other checks); `CHECKS` pairs each with its settings and bounds. The tests run seed 0 on the suite's
1 torch thread. `scripts/measure_test_margins.py` runs every check over several seeds and thread counts and
writes the worst value of each quantity beside its bound: a short training run ends somewhere else on another
CPU's kernels, so a bound is only as good as the margin measured for it.
"""

import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from policy_helpers import FORK_FRAMES, HORIZON, N_OBS, branch_chunk, fork_batch, sample_chunks, tiny_policy, train

from lerobot_flowpolicies.common.reflow_pairs import save_reflow_pairs

GAP = float(branch_chunk().pow(2).mean().sqrt())  # RMS distance from a branch of the fork to their average (0)


def branch_distances(chunks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """RMS distance of each chunk (n, T, 2) to the nearest branch, and its sign (+1 / -1 branch)."""
    plus = branch_chunk()
    d_plus = (chunks - plus).pow(2).mean(dim=(1, 2)).sqrt()
    d_minus = (chunks + plus).pow(2).mean(dim=(1, 2)).sqrt()
    return torch.minimum(d_plus, d_minus), torch.where(d_plus < d_minus, 1.0, -1.0)


def measure_fork_samples(
    policy_type: str, steps: int, seed: int = 0, lr: float = 2e-3, **overrides
) -> tuple[dict[str, float], object]:
    """Train on the fork (Adam, learning rate `lr`), sample 256 chunks. near_a_branch: the share of samples
    nearer a branch than half the way to the branches' average; share_on_plus: the + branch's share of those."""
    policy = tiny_policy(policy_type, seed=seed, **overrides)
    train(policy, steps, lr=lr, seed=seed)
    dist, side = branch_distances(sample_chunks(policy, 256, seed=seed + 1))
    near = dist < 0.5 * GAP
    return {
        "near_a_branch": float(near.float().mean()),
        "share_on_plus": float((side[near] > 0).float().mean()),
    }, policy


def measure_regression_fork(steps: int, seed: int = 0) -> tuple[dict[str, float], object]:
    """Train regression on the fork: the RMS of its chunks (the average is 0) and their least distance to a
    branch, both in units of the distance between a branch and the average."""
    policy = tiny_policy("regression_unet", seed=seed)
    train(policy, steps, seed=seed)
    chunks = sample_chunks(policy, 16, seed=seed + 1)
    dist, _ = branch_distances(chunks)
    return {
        "rms_from_average": float(chunks.pow(2).mean().sqrt()) / GAP,
        "least_branch_distance": float(dist.min()) / GAP,
    }, policy


def measure_reflow_student(
    coupling: str, teacher_steps: int, student_steps: int, seed: int = 0
) -> tuple[dict[str, float], object]:
    """Train a 10-step flow teacher on the fork, then a one-step reflow student on its ODE map (`online_teacher`:
    solved at every step; `fixed_pairs`: 4 pairs per frame, drawn once). error_ratio: the student's median RMS
    distance to the teacher's 10-step map from fresh noise, over the teacher's own one-step distance;
    branch_distance_ratio: the same ratio for the mean distance to the nearest branch."""
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        teacher = tiny_policy("flow_unet", seed=seed, num_inference_steps=10)
        train(teacher, teacher_steps, seed=seed)
        if coupling == "online_teacher":
            teacher.save_pretrained(folder / "teacher")
            source = {"reflow_teacher_path": str(folder / "teacher"), "reflow_teacher_steps": 10}
        else:
            noise = torch.randn(FORK_FRAMES * 4, HORIZON, 2, generator=torch.Generator().manual_seed(seed + 5))
            with torch.no_grad():
                action = teacher.diffusion.teacher_actions(fork_batch(len(noise)), noise, 10)
            table = [x.unflatten(0, (FORK_FRAMES, 4)) for x in (noise, action)]
            pairs = save_reflow_pairs(*table, {"horizon": HORIZON, "n_obs_steps": N_OBS}, folder / "pairs.safetensors")
            source = {"reflow_pairs_path": str(pairs)}
        student = tiny_policy("flow_unet", seed=seed + 1, num_inference_steps=1, **source)
        train(student, student_steps, seed=seed)
        noise = torch.randn(128, HORIZON, 2, generator=torch.Generator().manual_seed(seed + 3))
        with torch.no_grad():
            target = teacher.diffusion.teacher_actions(fork_batch(128), noise, 10)
        teacher.config.num_inference_steps = 1
        student_one, teacher_one = (
            sample_chunks(student, 128, seed=seed + 3),
            sample_chunks(teacher, 128, seed=seed + 3),
        )

        def error(chunks: torch.Tensor) -> float:
            return float((chunks - target).pow(2).mean(dim=(1, 2)).sqrt().median())

        values = {
            "error_ratio": error(student_one) / error(teacher_one),
            "branch_distance_ratio": float(
                branch_distances(student_one)[0].mean() / branch_distances(teacher_one)[0].mean()
            ),
        }
        return values, student


@dataclass(frozen=True)
class Bound:
    """low < value < high (either side may be open)."""

    low: float = float("-inf")
    high: float = float("inf")

    def holds(self, value: float) -> bool:
        return self.low < value < self.high

    def margin(self, value: float) -> float:
        """Distance to the nearer side, negative outside."""
        return min(value - self.low, self.high - value)

    def __str__(self) -> str:
        sides = ([f"> {self.low:g}"] if self.low > float("-inf") else []) + (
            [f"< {self.high:g}"] if self.high < float("inf") else []
        )
        return " and ".join(sides)


@dataclass(frozen=True)
class Check:
    """A test's training run (`measure(seed=...)` with `settings`) and the bounds it asserts."""

    name: str
    measure: Callable[..., tuple[dict[str, float], object]]
    settings: dict = field(default_factory=dict)
    bounds: dict[str, Bound] = field(default_factory=dict)

    def run(self, seed: int = 0) -> tuple[dict[str, float], object]:
        return self.measure(**self.settings, seed=seed)

    def assert_bounds(self, values: dict[str, float]) -> None:
        failed = [f"{k} = {values[k]:.4f}, needs {b}" for k, b in self.bounds.items() if not b.holds(values[k])]
        assert not failed, f"{self.name}: " + "; ".join(failed)


# few samples between the branches, and both branches sampled
FORK_BOUNDS = {"near_a_branch": Bound(low=0.9), "share_on_plus": Bound(low=0.1, high=0.9)}
CHECKS = {
    check.name: check
    for check in (
        Check("fork_flow_unet", measure_fork_samples, {"policy_type": "flow_unet", "steps": 400}, FORK_BOUNDS),
        Check(  # half the others' learning rate: MeanFlow fits the fork more steadily there
            "fork_meanflow_unet",
            measure_fork_samples,
            {"policy_type": "meanflow_unet", "steps": 400, "lr": 1e-3},
            FORK_BOUNDS,
        ),
        Check(
            "fork_shortcut_unet",
            measure_fork_samples,
            {"policy_type": "shortcut_unet", "steps": 600, "num_inference_steps": 4},
            FORK_BOUNDS,
        ),
        Check(
            "fork_regression_unet",
            measure_regression_fork,
            {"steps": 300},
            {"rms_from_average": Bound(high=0.15), "least_branch_distance": Bound(low=0.75)},
        ),
        *(
            Check(
                f"reflow_{coupling}",
                measure_reflow_student,
                {"coupling": coupling, "teacher_steps": 400, "student_steps": 600},
                {"error_ratio": Bound(high=0.5), "branch_distance_ratio": Bound(high=0.6)},
            )
            for coupling in ("online_teacher", "fixed_pairs")
        ),
    )
}
