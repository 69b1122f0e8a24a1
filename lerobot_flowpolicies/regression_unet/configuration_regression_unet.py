from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import UnetPolicyConfig


@PreTrainedConfig.register_subclass("regression_unet")
@dataclass
class RegressionUnetConfig(UnetPolicyConfig):
    """Deterministic regression with LeRobot's diffusion UNet: one forward pass per chunk, MSE loss."""
