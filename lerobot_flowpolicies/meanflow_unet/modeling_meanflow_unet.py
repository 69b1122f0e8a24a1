"""MeanFlow policy: the UNet predicts the average velocity u(z, t, t_end), one UNet call per chunk.

Training (Geng et al. 2025, Alg. 1, in this package's time convention, see `flows.meanflow`):
x0 ~ N(0, I), x1 = action chunk, (t, t_end) with t <= t_end, z = (1 - t) x0 + t x1, v = x1 - x0,
u_tgt = v + (t_end - t) du/dt (jvp with tangent (v, 1, 0)), loss ||u - stopgrad(u_tgt)||^2.
Inference (Alg. 2): x1 = x0 + u(x0, 0, 1).

The second time input: the UNet embeds its timestep with a sinusoidal MLP, concatenates that embedding
with the observation condition, and feeds the result to every block's FiLM layer. `IntervalTimeEncoder`
replaces that MLP by the sum of two of the same kind, one for t and a new one for the interval
t_end - t, so the interval reaches every FiLM layer exactly as t does and the UNet's shapes stay LeRobot's.
"""

import copy

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkModel, UnetChunkPolicy
from lerobot_flowpolicies.flows import (
    linear_path,
    meanflow_loss,
    meanflow_sample,
    meanflow_target,
    sample_meanflow_times,
)
from lerobot_flowpolicies.meanflow_unet.configuration_meanflow_unet import MeanflowUnetConfig


class IntervalTimeEncoder(nn.Module):
    """(B, 2) [t, t_end - t], already scaled -> embed_t(t) + embed_interval(t_end - t), (B, embed_dim)."""

    def __init__(self, time_encoder: nn.Module):
        super().__init__()
        self.time = time_encoder
        self.interval = copy.deepcopy(time_encoder)
        for module in self.interval.modules():
            if isinstance(module, nn.Linear):
                module.reset_parameters()

    def forward(self, times: Tensor) -> Tensor:
        return self.time(times[:, 0]) + self.interval(times[:, 1])


class MeanflowUnetModel(UnetChunkModel):
    config: MeanflowUnetConfig

    def __init__(self, config: MeanflowUnetConfig):
        super().__init__(config)
        self.unet.diffusion_step_encoder = IntervalTimeEncoder(self.unet.diffusion_step_encoder)

    def average_velocity(self, z: Tensor, t: Tensor, t_end: Tensor, global_cond: Tensor) -> Tensor:
        """z (B, horizon, action_dim) at time t (B,) -> average velocity over [t, t_end], same shape as z."""
        times = torch.stack([self.unet_time(t), self.unet_time(t_end - t)], dim=-1)
        return self.unet(z, times, global_cond=global_cond)

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None) -> Tensor:
        x0 = self.prior_noise(batch_size, generator, noise)
        u = lambda z, t, t_end: self.average_velocity(z, t, t_end, global_cond)  # noqa: E731
        return meanflow_sample(u, x0, self.config.num_inference_steps)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self._prepare_global_conditioning(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        t, t_end = sample_meanflow_times(
            x1.shape[0],
            self.config.equal_time_fraction,
            self.config.time_distribution,
            device=x1.device,
            logit_normal_mean=self.config.logit_normal_mean,
            logit_normal_std=self.config.logit_normal_std,
        )
        z, v = linear_path(x0, x1, t)
        u, u_target = meanflow_target(self.average_velocity, z, t, t_end, v, condition=global_cond)
        return meanflow_loss(u, u_target, self.config.adaptive_weight_power, mask=self.padding_mask(batch))


class MeanflowUnetPolicy(UnetChunkPolicy):
    config_class = MeanflowUnetConfig
    name = "meanflow_unet"
    model_class = MeanflowUnetModel
