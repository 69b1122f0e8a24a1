"""Shortcut policy: the UNet is told its step size and learns that one step of size d is two of size d / 2.

Training (Frans et al. 2025, in this package's time convention, see `flows.shortcut`), per batch of B chunks:
x0 ~ N(0, I), x1 = action chunk, z = (1 - t) x0 + t x1. The first round(B * bootstrap_fraction) samples
take a step size d and a start t on d's grid, and the target is the mean of the network's own two half steps
(no gradient); the others take t from `time_distribution` and the flow-matching target x1 - x0 for the empty
step u(z, t, t). Loss: mean squared error over both. The reference code builds the targets with an EMA of
the weights; LeRobot's diffusion training keeps none, so the trained weights build them here.
Inference: K equal steps, x_{t + 1/K} = x_t + u(x_t, t, t + 1/K) / K. The network is
`AverageVelocityUnetModel`'s.
"""

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.modeling_average_velocity_unet import AverageVelocityUnetModel
from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkPolicy
from lerobot_flowpolicies.flows import linear_path, sample_shortcut_steps, sample_time, shortcut_target
from lerobot_flowpolicies.shortcut_unet.configuration_shortcut_unet import ShortcutUnetConfig


class ShortcutUnetModel(AverageVelocityUnetModel):
    config: ShortcutUnetConfig

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self.encode_observations(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        n = round(x1.shape[0] * self.config.bootstrap_fraction)
        t_step, d = sample_shortcut_steps(n, self.config.max_steps, device=x1.device)
        t = torch.cat([t_step, sample_time(x1.shape[0] - n, **self.config.time_law, device=x1.device)])
        t_end = torch.cat([t_step + d, t[n:]])
        z, v = linear_path(x0, x1, t)
        target = v.clone()
        target[:n] = shortcut_target(self.average_velocity, z[:n], t_step, d, self.config.max_steps, global_cond[:n])
        return self.mse(self.average_velocity(z, t, t_end, global_cond), target, batch)


class ShortcutUnetPolicy(UnetChunkPolicy):
    config_class = ShortcutUnetConfig
    name = "shortcut_unet"
    model_class = ShortcutUnetModel
