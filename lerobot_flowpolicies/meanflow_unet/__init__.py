from lerobot_flowpolicies.meanflow_unet.configuration_meanflow_unet import MeanflowUnetConfig

__all__ = ["MeanflowUnetConfig"]
