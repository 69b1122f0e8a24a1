from lerobot_flowpolicies.regression_unet.configuration_regression_unet import RegressionUnetConfig

__all__ = ["RegressionUnetConfig"]
