from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import GenerativeUnetConfig, PolicyConfigError


@PreTrainedConfig.register_subclass("shortcut_unet")
@dataclass
class ShortcutUnetConfig(GenerativeUnetConfig):
    """A shortcut model (Frans et al. 2025) with LeRobot's diffusion UNet: one network, one training phase,
    1 to `max_steps / 2` sampling steps per chunk.

    Args:
        num_inference_steps: sampling steps (NFE), a power of two up to `max_steps / 2`: the step sizes
            trained (1 / max_steps is trained as the empty, flow-matching step only).
        max_steps: the finest grid of step sizes, 1 / max_steps; the reference code's 128.
        bootstrap_fraction: share of each batch trained on self-consistency targets (two half steps), the
            rest on flow matching; the reference code's 1/8.
        time_distribution, logit_normal_mean, logit_normal_std: how the flow-matching samples' times are
            drawn (`GenerativeUnetConfig`); the self-consistency samples start on their step size's grid.
    """

    num_inference_steps: int | None = 1
    max_steps: int = 128
    bootstrap_fraction: float = 0.125

    def __post_init__(self):
        super().__post_init__()
        if self.max_steps < 2 or self.max_steps & (self.max_steps - 1):
            raise PolicyConfigError(f"max_steps must be a power of two >= 2, got {self.max_steps}")
        k = self.num_inference_steps
        if k > self.max_steps // 2 or k & (k - 1):
            raise PolicyConfigError(
                f"num_inference_steps must be a power of two <= max_steps / 2 ({self.max_steps // 2}), the step "
                f"sizes trained; got {k}"
            )
        if not 0.0 < self.bootstrap_fraction < 1.0:
            raise PolicyConfigError(f"bootstrap_fraction must be in (0, 1), got {self.bootstrap_fraction}")
