"""Regression baseline: the diffusion UNet as a plain function of the observation.

The UNet gets a fixed all-zeros input chunk and timestep 0, so its output depends on the observation
alone; trained with MSE, it predicts the mean action chunk given the observation.
"""

from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkModel, UnetChunkPolicy
from lerobot_flowpolicies.regression_unet.configuration_regression_unet import RegressionUnetConfig


class RegressionUnetModel(UnetChunkModel):
    def predict(self, global_cond: Tensor) -> Tensor:
        """(B, global_cond_dim) -> (B, horizon, action_dim)."""
        batch_size = global_cond.shape[0]
        fixed_input = global_cond.new_zeros(batch_size, self.config.horizon, self.config.action_feature.shape[0])
        return self.unet(fixed_input, global_cond.new_zeros(batch_size), global_cond=global_cond)

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None) -> Tensor:
        return self.predict(global_cond)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        return self.mse(self.predict(self.encode_observations(batch)), batch[ACTION], batch)


class RegressionUnetPolicy(UnetChunkPolicy):
    config_class = RegressionUnetConfig
    name = "regression_unet"
    model_class = RegressionUnetModel
