from lerobot_flowpolicies.consistency_unet.configuration_consistency_unet import ConsistencyUnetConfig

__all__ = ["ConsistencyUnetConfig"]
