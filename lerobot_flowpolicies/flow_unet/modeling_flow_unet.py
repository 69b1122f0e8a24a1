"""Flow-matching policy: the UNet is a velocity field, actions are its Euler ODE solution from noise.

Training (Lipman et al. 2023, Alg. 1): x0 ~ N(0, I), x1 = action chunk, a coupling between them (for reflow,
x1 is the teacher's ODE solution from x0: online, or a pair drawn once, see `reflow_pairs`), t ~ p(t),
x_t = (1 - t) x0 + t x1, loss ||v(x_t, t | o) - (x1 - x0)||^2.
Inference (Alg. 2): K Euler steps from x0 ~ N(0, T^2 I), T = `sampling_temperature` (1 by default).
"""

from pathlib import Path

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkModel, UnetChunkPolicy
from lerobot_flowpolicies.flow_unet.configuration_flow_unet import FlowUnetConfig
from lerobot_flowpolicies.flow_unet.reflow_pairs import load_reflow_pairs, pairs_metadata
from lerobot_flowpolicies.flows import couple, euler, linear_path, sample_time

# The teacher's fields that must equal the student's for its actions to be valid training targets.
REFLOW_MATCHING_FIELDS = ("horizon", "n_obs_steps", "input_features", "output_features", "normalization_mapping")


class FlowUnetModel(UnetChunkModel):
    config: FlowUnetConfig

    def velocity(self, x: Tensor, t: Tensor, global_cond: Tensor) -> Tensor:
        """x (B, horizon, action_dim), t (B,), global_cond (B, D) -> velocity (B, horizon, action_dim)."""
        return self.unet(x, self.unet_time(t), global_cond=global_cond)

    def solve(self, x0: Tensor, global_cond: Tensor, num_steps: int) -> Tensor:
        return euler(lambda x, t: self.velocity(x, t, global_cond), x0, num_steps)

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None) -> Tensor:
        x0 = self.prior_noise(batch_size, generator, noise)
        return self.solve(x0, global_cond, self.config.num_inference_steps)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self._prepare_global_conditioning(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        if self.config.reflow_pairs_path is not None:
            x0, x1 = self.reflow_pair(batch["index"])
        elif self.config.reflow_teacher_path is not None:
            x1 = self.reflow_teacher().diffusion.teacher_actions(batch, x0, self.config.reflow_teacher_steps)
        else:
            x0 = couple(x0, x1, self.config.coupling)
        t = sample_time(x1.shape[0], self.config.time_distribution, device=x1.device)
        x_t, target = linear_path(x0, x1, t)
        return self.mse(self.velocity(x_t, t, global_cond), target, batch)

    @torch.no_grad()
    def teacher_actions(self, batch: dict[str, Tensor], x0: Tensor, num_steps: int) -> Tensor:
        """As a reflow teacher: the ODE solution from x0 (B, horizon, action_dim) for the batch's observations."""
        return self.solve(x0, self._prepare_global_conditioning(batch), num_steps)

    def reflow_pair(self, index: Tensor) -> tuple[Tensor, Tensor]:
        """(x0, x1), each (B, horizon, action_dim): for each frame index (B,), one of its pairs in the
        `reflow_pairs_path` table, at random. The table is loaded on first use and kept out of the module tree."""
        pairs = self.__dict__.get("_reflow_pairs")
        if pairs is None:
            pairs = self.__dict__["_reflow_pairs"] = self._load_reflow_pairs()
        noise, action = pairs
        index = index.cpu()  # the table stays on the CPU; one transfer, then the check reads it there
        if int(index.max()) >= len(noise):
            raise IndexError(f"Frame index {int(index.max())} is outside the reflow pairs' {len(noise)} frames")
        choice = torch.randint(noise.shape[1], index.shape)
        device = next(self.parameters()).device
        return noise[index, choice].to(device), action[index, choice].to(device)

    def _load_reflow_pairs(self) -> tuple[Tensor, Tensor]:
        path = Path(self.config.reflow_pairs_path)
        if not path.is_file():
            raise FileNotFoundError(
                f"reflow_pairs_path={str(path)!r} is not a file: draw it with lerobot-flowpolicies-reflow-pairs"
            )
        description = pairs_metadata(path)
        for name in ("horizon", "n_obs_steps"):
            if description[name] != getattr(self.config, name):
                student = getattr(self.config, name)
                raise ValueError(f"Reflow pairs have {name}={description[name]}, the student {student}")
        return load_reflow_pairs(path)

    def reflow_teacher(self) -> "FlowUnetPolicy":
        """The frozen teacher, loaded on first use (so evaluating a reflowed student never needs it).

        It is kept out of the module tree: not in the student's parameters, state dict, optimizer or
        DDP wrapper, and moved to the student's device here.
        """
        device = next(self.parameters()).device
        teacher = self.__dict__.get("_reflow_teacher")
        if teacher is None:
            teacher = FlowUnetPolicy.from_pretrained(self.config.reflow_teacher_path)
            for name in REFLOW_MATCHING_FIELDS:
                if getattr(teacher.config, name) != getattr(self.config, name):
                    raise ValueError(
                        f"Reflow teacher and student differ in {name}: {getattr(teacher.config, name)} "
                        f"vs {getattr(self.config, name)}"
                    )
            teacher.requires_grad_(False)
            self.__dict__["_reflow_teacher"] = teacher
        return teacher.to(device).eval()


class FlowUnetPolicy(UnetChunkPolicy):
    config_class = FlowUnetConfig
    name = "flow_unet"
    model_class = FlowUnetModel
