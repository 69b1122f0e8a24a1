from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import GenerativeUnetConfig


@PreTrainedConfig.register_subclass("meanflow_unet")
@dataclass
class MeanflowUnetConfig(GenerativeUnetConfig):
    """MeanFlow (Geng et al. 2025) with LeRobot's diffusion UNet: one-step action chunks.

    Args:
        num_inference_steps: sampling steps (NFE); 1 is the paper's one-step sampler.
        time_distribution, logit_normal_mean, logit_normal_std: how t and t_end are drawn. The paper's
            best ImageNet setting is logit-normal(-0.4, 1) with data at time 0, i.e. `logit_normal` with
            mean +0.4 here (data at time 1). Uniform is the default: on the fork test (tests/) it put 94%
            of one-step samples on a branch after 600 steps, logit-normal 19% (49% after 1500).
        equal_time_fraction: fraction of samples with t_end = t (plain flow matching); the paper's best
            one-step setting uses 0.75 (25% of samples with r != t).
        adaptive_weight_power: p of the paper's adaptive loss weight stopgrad(1 / (error + 1e-3)^p) on the
            squared error; 0 is plain MSE. The paper's default p = 1 is ours: with p = 0 only 10% of
            one-step samples reached a branch of the fork at the same budget.
    """

    num_inference_steps: int | None = 1
    logit_normal_mean: float = 0.4
    logit_normal_std: float = 1.0
    equal_time_fraction: float = 0.75
    adaptive_weight_power: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.equal_time_fraction <= 1.0:
            raise ValueError(f"equal_time_fraction must be in [0, 1], got {self.equal_time_fraction}")
        if self.adaptive_weight_power < 0:
            raise ValueError(f"adaptive_weight_power must be >= 0, got {self.adaptive_weight_power}")
