from lerobot_flowpolicies.flow_unet.configuration_flow_unet import FlowUnetConfig

__all__ = ["FlowUnetConfig"]
