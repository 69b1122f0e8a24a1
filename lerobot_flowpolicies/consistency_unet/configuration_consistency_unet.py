from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import ChainedSamplingConfig, PolicyConfigError

FLOW_MATCHING_LOSSES = ("pseudo_huber", "mse")


@PreTrainedConfig.register_subclass("consistency_unet")
@dataclass
class ConsistencyUnetConfig(ChainedSamplingConfig):
    """Consistency distillation of a `flow_unet` or LeRobot `diffusion` teacher (CTM's local form, as in Consistency
    Policy, Prasad et al. 2024) with LeRobot's diffusion UNet told where its step ends: 1 or more UNet calls per
    chunk.

    Args:
        num_inference_steps: sampling steps (NFE), equal jumps from noise to data; 1 is the one-step policy.
        teacher_path: the trained `flow_unet` checkpoint (a `pretrained_model` folder) whose ODE the student
            learns, or a `diffusion` one (epsilon prediction), whose probability-flow ODE (DDIM's) it learns;
            needed for training only, opened where training first needs it.
        student_init_path: the `flow_unet` checkpoint whose weights start the student (e.g. a reflow student); the
            teacher's if None (required with a `diffusion` teacher). The new input for the jump's length starts at
            zero, so that the student's first jumps are Euler steps of that checkpoint's velocity.
        teacher_step: the length of the teacher's Euler step inside each target (`flows.consistency`).
        consistency_fraction: share of each batch trained on consistency targets; the rest on flow matching
            (the empty jump u(z_t, t, t) against x1 - x0), Consistency Policy's auxiliary loss.
        huber_c: the pseudo-Huber distance's c, on the per-element mean squared error (improved consistency
            training's 0.00054 sqrt(d) on the norm of d elements).
        flow_matching_loss: the flow-matching rows' distance: `pseudo_huber`, the consistency rows' own (about the
            error's norm: it fits a median-like velocity where x1 - x0 varies given z_t, not its mean), or `mse`,
            the squared error of flow matching (the conditional mean, as Consistency Policy's auxiliary loss).
        time_distribution, logit_normal_mean, logit_normal_std: the flow-matching samples' times.
        chain_time, stall_distance: chained sampling (a chunk's jumps over [t0, 1]) and restart after a stall
            (`ChainedSamplingConfig`).
    """

    num_inference_steps: int | None = 1
    teacher_path: str | None = None
    student_init_path: str | None = None
    teacher_step: float = 0.1
    consistency_fraction: float = 0.5
    huber_c: float = 0.00054
    flow_matching_loss: str = "pseudo_huber"

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 < self.teacher_step <= 1.0:
            raise PolicyConfigError(f"teacher_step must be in (0, 1], got {self.teacher_step}")
        if not 0.0 < self.consistency_fraction <= 1.0:
            raise PolicyConfigError(f"consistency_fraction must be in (0, 1], got {self.consistency_fraction}")
        if not self.huber_c > 0:
            raise PolicyConfigError(f"huber_c must be > 0, got {self.huber_c}")
        if self.flow_matching_loss not in FLOW_MATCHING_LOSSES:
            raise PolicyConfigError(
                f"Unknown flow_matching_loss {self.flow_matching_loss!r}; choose one of {FLOW_MATCHING_LOSSES}"
            )
