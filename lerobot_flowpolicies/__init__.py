"""lerobot-flowpolicies: `regression_unet`, `flow_unet`, `meanflow_unet` and `shortcut_unet` policy types for
LeRobot.

Importing the package registers the four configuration classes with LeRobot's `PreTrainedConfig`
registry; LeRobot then finds each policy class in the sibling `modeling_*` module and its processors in
`processor_*` by naming convention.
"""

from lerobot_flowpolicies.flow_unet import FlowUnetConfig
from lerobot_flowpolicies.meanflow_unet import MeanflowUnetConfig
from lerobot_flowpolicies.regression_unet import RegressionUnetConfig
from lerobot_flowpolicies.shortcut_unet import ShortcutUnetConfig

__all__ = ["FlowUnetConfig", "MeanflowUnetConfig", "RegressionUnetConfig", "ShortcutUnetConfig"]
