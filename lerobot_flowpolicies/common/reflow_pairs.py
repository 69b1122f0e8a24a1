"""The reflow pairs table: for every frame of a dataset, M noise chunks and a teacher's ODE solution from each,
in the policy's normalized action space (Liu et al. 2023's fixed coupling; drawn by
`flow_unet.draw_reflow_pairs`).

A student trained on the same dataset (`flow_unet` with `--policy.reflow_pairs_path=FILE`) takes its (x0, x1)
from the table by each window's frame `index` (`ReflowPairs.pick`), so a reflow step costs what a flow-matching
step costs.
"""

import json
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file
from torch import Tensor


def pairs_metadata(path: str | Path) -> dict:
    """The table's description: teacher, teacher_type (where recorded), teacher_steps, repo_id, num_frames,
    pairs_per_frame, horizon, n_obs_steps, seed."""
    with safe_open(str(path), "pt") as f:
        return json.loads(f.metadata()["reflow_pairs"])


def save_reflow_pairs(noise: Tensor, action: Tensor, description: dict, output: str | Path) -> Path:
    """Write the table: noise, action (num_frames, pairs_per_frame, horizon, action_dim), and its description.
    Written beside `output` and then renamed, so that an interrupted write leaves no table behind."""
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".partial")
    save_file({"noise": noise, "action": action}, str(partial), metadata={"reflow_pairs": json.dumps(description)})
    return partial.replace(output)


def load_reflow_pairs(path: str | Path) -> tuple[Tensor, Tensor]:
    """noise, action: (num_frames, pairs_per_frame, horizon, action_dim) each; row i belongs to frame index i."""
    tensors = load_file(str(path))
    return tensors["noise"], tensors["action"]


class ReflowPairs:
    """A table opened for a student: checked against the student's horizon and observation steps, kept on the
    CPU, and read by frame index."""

    def __init__(self, path: str | Path, horizon: int, n_obs_steps: int):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"reflow_pairs_path={str(path)!r} is not a file: draw it with lerobot-flowpolicies-reflow-pairs"
            )
        description = pairs_metadata(path)
        for name, student in (("horizon", horizon), ("n_obs_steps", n_obs_steps)):
            if description[name] != student:
                raise ValueError(f"Reflow pairs have {name}={description[name]}, the student {student}")
        self.noise, self.action = load_reflow_pairs(path)

    def pick(self, index: Tensor, device: torch.device) -> tuple[Tensor, Tensor]:
        """(x0, x1), each (B, horizon, action_dim) on `device`: for each frame index (B,), one of its pairs at
        random."""
        index = index.cpu()  # the table stays on the CPU; one transfer, then the check reads it there
        if int(index.max()) >= len(self.noise):
            raise IndexError(f"Frame index {int(index.max())} is outside the reflow pairs' {len(self.noise)} frames")
        choice = torch.randint(self.noise.shape[1], index.shape)
        return self.noise[index, choice].to(device), self.action[index, choice].to(device)
