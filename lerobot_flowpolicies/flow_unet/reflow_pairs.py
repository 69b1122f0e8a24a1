"""The reflow pairs table: for every frame of a dataset, M noise chunks and a teacher's ODE solution from each,
in the policy's normalized action space (Liu et al. 2023's fixed coupling; drawn by `draw_reflow_pairs`).

A `flow_unet` trained with `--policy.reflow_pairs_path=FILE` on the same dataset takes its (x0, x1) from the
table by each window's frame `index`, so a reflow step costs what a flow-matching step costs.
"""

import json
from pathlib import Path

from safetensors import safe_open
from safetensors.torch import load_file, save_file
from torch import Tensor


def pairs_metadata(path: str | Path) -> dict:
    """The table's description: teacher, teacher_steps, repo_id, num_frames, pairs_per_frame, horizon,
    n_obs_steps, seed."""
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
