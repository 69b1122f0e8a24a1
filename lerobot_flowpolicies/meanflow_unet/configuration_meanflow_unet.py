from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import GenerativeUnetConfig, PolicyConfigError


@PreTrainedConfig.register_subclass("meanflow_unet")
@dataclass
class MeanflowUnetConfig(GenerativeUnetConfig):
    """MeanFlow (Geng et al. 2025) with LeRobot's diffusion UNet: one-step action chunks.

    Args:
        num_inference_steps: sampling steps (NFE); 1 is the paper's one-step sampler.
        time_distribution, logit_normal_mean, logit_normal_std: how t and t_end are drawn
            (`GenerativeUnetConfig`). The paper's best ImageNet setting is logit-normal(-0.4, 1) with data at
            time 0, i.e. `logit_normal` with mean +0.4 here (data at time 1), the default mean; the default
            law is uniform, not the paper's (report/report.md compares both on Push-T).
        equal_time_fraction: fraction of samples with t_end = t (plain flow matching); the default is the
            paper's best one-step setting, 0.75 (a quarter of the samples with t_end > t).
        adaptive_weight_power: p of the paper's adaptive loss weight stopgrad(1 / (error + 1e-3)^p) on the
            squared error; 0 is plain MSE. The default is the paper's p = 1: with plain MSE, fewer one-step
            samples reach a branch of the fork test within the same training steps.
    """

    num_inference_steps: int | None = 1
    logit_normal_mean: float = 0.4
    equal_time_fraction: float = 0.75
    adaptive_weight_power: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.equal_time_fraction <= 1.0:
            raise PolicyConfigError(f"equal_time_fraction must be in [0, 1], got {self.equal_time_fraction}")
        if self.adaptive_weight_power < 0:
            raise PolicyConfigError(f"adaptive_weight_power must be >= 0, got {self.adaptive_weight_power}")
