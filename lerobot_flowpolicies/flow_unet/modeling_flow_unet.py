"""Flow-matching policy: the UNet is a velocity field, actions are its Euler ODE solution from noise.

Training (Lipman et al. 2023, Alg. 1): x0 ~ N(0, I), x1 = action chunk, a coupling between them (for reflow,
x1 is the teacher's ODE solution from x0: online, or a pair drawn once, see `reflow_pairs`), t ~ p(t),
x_t = (1 - t) x0 + t x1, loss ||v(x_t, t | o) - (x1 - x0)||^2.
Inference (Alg. 2): K Euler steps from x0 ~ N(0, T^2 I), T = `sampling_temperature` (1 by default); chained
(`chain_time` t0 > 0, the chunks `select_action` draws in an episode), from (1 - t0) x0 + t0 (the previous chunk
moved onto the new one's times) at time t0; after a stall (`stall_distance`), from fresh N(0, I) at time 0.
"""

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_flowpolicies.common.chained_sampling import ChainedSamplingModel, ChainedSamplingPolicy
from lerobot_flowpolicies.common.reflow_pairs import ReflowPairs
from lerobot_flowpolicies.common.teacher import off_tree, training_teacher
from lerobot_flowpolicies.flow_unet.configuration_flow_unet import FlowUnetConfig
from lerobot_flowpolicies.flows import couple, euler, linear_path, sample_time


class FlowUnetModel(ChainedSamplingModel):
    config: FlowUnetConfig

    def velocity(self, x: Tensor, t: Tensor, global_cond: Tensor, unet: nn.Module | None = None) -> Tensor:
        """x (B, horizon, action_dim), t (B,), global_cond (B, D) -> the velocity (B, horizon, action_dim) of `unet`
        (a UNet of this model's shape, e.g. a copy trained apart; this model's if None)."""
        unet = self.unet if unet is None else unet
        return unet(x, self.unet_time(t), global_cond=global_cond)

    def solve(self, x0: Tensor, global_cond: Tensor, num_steps: int, t_start: float | Tensor = 0.0) -> Tensor:
        return euler(lambda x, t: self.velocity(x, t, global_cond), x0, num_steps, t_start=t_start)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self.encode_observations(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        if self.config.reflow_pairs_path is not None:
            x0, x1 = self.reflow_pair(batch["index"])
        elif self.config.reflow_teacher_path is not None:
            x1 = self.reflow_teacher().diffusion.teacher_actions(batch, x0, self.config.reflow_teacher_steps)
        else:
            x0 = couple(x0, x1, self.config.coupling)
        t = sample_time(x1.shape[0], **self.config.time_law, device=x1.device)
        x_t, target = linear_path(x0, x1, t)
        return self.mse(self.velocity(x_t, t, global_cond), target, batch)

    @torch.no_grad()
    def teacher_actions(self, batch: dict[str, Tensor], x0: Tensor, num_steps: int) -> Tensor:
        """As a reflow teacher: the ODE solution from x0 (B, horizon, action_dim) for the batch's observations."""
        return self.solve(x0, self.encode_observations(batch), num_steps)

    def reflow_pair(self, index: Tensor) -> tuple[Tensor, Tensor]:
        """(x0, x1), each (B, horizon, action_dim): for each frame index (B,), one of its pairs in the
        `reflow_pairs_path` table, at random (the table is opened on first use)."""
        config = self.config
        table = off_tree(
            self, "_reflow_pairs", lambda: ReflowPairs(config.reflow_pairs_path, config.horizon, config.n_obs_steps)
        )
        return table.pick(index, next(self.parameters()).device)

    def reflow_teacher(self) -> "FlowUnetPolicy":
        """The frozen `reflow_teacher_path` teacher, loaded on first use and moved to the student's device."""
        return training_teacher(
            self, self.config.reflow_teacher_path, FlowUnetPolicy, self.config, "reflow_teacher_path"
        )


class FlowUnetPolicy(ChainedSamplingPolicy):
    config_class = FlowUnetConfig
    name = "flow_unet"
    model_class = FlowUnetModel
