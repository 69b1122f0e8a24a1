from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import GenerativeUnetConfig, PolicyConfigError


@PreTrainedConfig.register_subclass("dmd_unet")
@dataclass
class DmdUnetConfig(GenerativeUnetConfig):
    """A one-step generator distilled from a `flow_unet` or LeRobot `diffusion` teacher by distribution matching
    (DMD, Yin et al. 2024; OneDP, Wang et al. 2025), with LeRobot's diffusion UNet: an action chunk is one Euler
    step z + v(z, 0) from noise z, one UNet call.

    Args:
        teacher_path: the trained `flow_unet` or `diffusion` checkpoint (a `pretrained_model` folder) whose
            distribution the generator learns; needed for training only, opened where training first needs it.
        generator_init_path: the `flow_unet` checkpoint whose weights start the generator (e.g. a reflow
            student); a `flow_unet` teacher's if None (required with a diffusion teacher). The "fake" network
            starts from the teacher's UNet and is trained with the teacher's loss.
        fake_lr_scale: the fake network's learning rate as a multiple of `optimizer_lr` (the generator's).
        dmd_time_min, dmd_time_max: the range of the uniform times at which the KL gradient is taken.
        time_distribution, logit_normal_mean, logit_normal_std: the times of the fake network's loss.

    The defaults are OneDP's where it states them: Adam with beta1 = 0, a fake network that learns 20 times
    faster than the generator, times in [0.02, 0.98].
    """

    num_inference_steps: int | None = 1
    teacher_path: str | None = None
    generator_init_path: str | None = None
    fake_lr_scale: float = 20.0
    dmd_time_min: float = 0.02
    dmd_time_max: float = 0.98
    optimizer_lr: float = 1e-5
    optimizer_betas: tuple = (0.0, 0.999)

    def __post_init__(self):
        super().__post_init__()
        if self.num_inference_steps != 1:
            raise PolicyConfigError(
                f"a dmd_unet generator makes one UNet call per chunk: num_inference_steps must be 1, got "
                f"{self.num_inference_steps}"
            )
        if not 0.0 <= self.dmd_time_min < self.dmd_time_max <= 1.0:
            raise PolicyConfigError(
                f"need 0 <= dmd_time_min < dmd_time_max <= 1, got {self.dmd_time_min} and {self.dmd_time_max}"
            )
        if self.fake_lr_scale <= 0:
            raise PolicyConfigError(f"fake_lr_scale must be > 0, got {self.fake_lr_scale}")
