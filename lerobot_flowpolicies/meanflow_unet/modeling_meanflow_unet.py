"""MeanFlow policy: the UNet predicts the average velocity u(z, t, t_end), one UNet call per chunk.

Training (Geng et al. 2025, Alg. 1, in this package's time convention, see `flows.meanflow`):
x0 ~ N(0, I), x1 = action chunk, (t, t_end) with t <= t_end, z = (1 - t) x0 + t x1, v = x1 - x0,
u_tgt = v + (t_end - t) du/dt (jvp with tangent (v, 1, 0)), loss ||u - stopgrad(u_tgt)||^2.
Inference (Alg. 2): x1 = x0 + u(x0, 0, 1). The network is `AverageVelocityUnetModel`'s.
"""

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.modeling_average_velocity_unet import AverageVelocityUnetModel
from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkPolicy
from lerobot_flowpolicies.flows import linear_path, meanflow_loss, meanflow_target, sample_meanflow_times
from lerobot_flowpolicies.meanflow_unet.configuration_meanflow_unet import MeanflowUnetConfig


class MeanflowUnetModel(AverageVelocityUnetModel):
    config: MeanflowUnetConfig

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self.encode_observations(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        t, t_end = sample_meanflow_times(
            x1.shape[0], self.config.equal_time_fraction, **self.config.time_law, device=x1.device
        )
        z, v = linear_path(x0, x1, t)
        u, u_target = meanflow_target(self.average_velocity, z, t, t_end, v, condition=global_cond)
        return meanflow_loss(u, u_target, self.config.adaptive_weight_power, mask=self.padding_mask(batch))


class MeanflowUnetPolicy(UnetChunkPolicy):
    config_class = MeanflowUnetConfig
    name = "meanflow_unet"
    model_class = MeanflowUnetModel
