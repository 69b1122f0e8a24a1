"""The configuration our three policies share: LeRobot's `DiffusionConfig`, with Push-T defaults."""

from dataclasses import dataclass, field
from functools import cache

import torch
from diffusers.schedulers.scheduling_ddpm import DDPMScheduler
from lerobot.configs.types import NormalizationMode
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

from lerobot_flowpolicies.flows import TIME_DISTRIBUTIONS


class PolicyConfigError(Exception):
    """A configuration value that this plugin's policies cannot run with.

    Not a ValueError on purpose: draccus, which builds every LeRobot config (from the command line and from a
    checkpoint's config.json), replaces a TypeError or ValueError raised while building one by its own
    "Couldn't instantiate class ...", which leaves the reason in the chained traceback only. This error
    passes through draccus, so its message is the last line the user reads.
    """


@dataclass
class UnetPolicyConfig(DiffusionConfig):
    """LeRobot's diffusion configuration, reused so that the observation encoder (ResNet18 + spatial
    softmax), the conditional 1D UNet, the observation/action windows, normalization, the optimizer and the
    LR schedule are LeRobot's own and read the same fields. Only the generative head differs; its
    noise-scheduler fields (`noise_scheduler_type`, `beta_*`, `prediction_type`, `clip_sample*`) are
    unused by our policies.

    Defaults differ from LeRobot's diffusion where Push-T (Chi et al. 2023) differs: horizon 16, 8 action
    steps, a ResNet18 trained from scratch with group norm (nothing is downloaded), 84x84 random crops,
    and environment-state features (Push-T's keypoints, in pixels) min-max normalized to [-1, 1] as the
    paper does: LeRobot's diffusion mapping has no ENV entry, so it feeds them to the UNet raw.

    Args:
        time_embedding_scale: continuous time t in [0, 1] enters the UNet's sinusoidal timestep embedding
            as `t * time_embedding_scale`; 100 spans the range the UNet sees for DDPM's 100 integer steps.
    """

    horizon: int = 16
    n_action_steps: int = 8
    pretrained_backbone_weights: str | None = None
    use_group_norm: bool = True
    crop_shape: tuple[int, int] | None = (84, 84)
    time_embedding_scale: float = 100.0
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MIN_MAX,
            "ENV": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    def __post_init__(self):
        try:
            super().__post_init__()
        except ValueError as e:  # LeRobot's own checks, e.g. a horizon the UNet cannot halve
            raise PolicyConfigError(str(e)) from e
        if self.n_action_steps > self.horizon - self.n_obs_steps + 1:
            raise PolicyConfigError(
                f"n_action_steps ({self.n_action_steps}) must be <= horizon - n_obs_steps + 1 "
                f"({self.horizon - self.n_obs_steps + 1})"
            )
        if self.num_inference_steps is not None and self.num_inference_steps < 1:
            raise PolicyConfigError(f"num_inference_steps must be >= 1, got {self.num_inference_steps}")


@dataclass
class GenerativeUnetConfig(UnetPolicyConfig):
    """What the sampling policies add: a required number of sampling steps (= NFE per chunk, changeable at
    eval time with `--policy.num_inference_steps=K`), the law of the training times, and the sampling
    temperature: the prior noise is N(0, temperature^2 I) at inference (training always draws N(0, I)); 1
    samples the learned distribution, 0 maps the zero chunk deterministically.

    Args:
        time_distribution: one of `flows.TIME_DISTRIBUTIONS`; `logit_normal` is sigmoid(mean + std * N(0, 1))
            with `logit_normal_mean` and `logit_normal_std`; `ddpm` the noise levels of this config's DDPM
            scheduler fields (`num_train_timesteps`, `beta_schedule`, `beta_start`, `beta_end`: LeRobot
            diffusion's), weighted as its epsilon-prediction training weighs them (`flows.ddpm_times`).
    """

    time_distribution: str = "uniform"
    logit_normal_mean: float = 0.0
    logit_normal_std: float = 1.0
    sampling_temperature: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        if self.sampling_temperature < 0:
            raise PolicyConfigError(f"sampling_temperature must be >= 0, got {self.sampling_temperature}")
        if self.num_inference_steps is None:
            raise PolicyConfigError("num_inference_steps must be set (network calls per action chunk)")
        if self.time_distribution not in TIME_DISTRIBUTIONS:
            raise PolicyConfigError(
                f"Unknown time_distribution {self.time_distribution!r}; choose one of {TIME_DISTRIBUTIONS}"
            )
        if self.logit_normal_std <= 0:
            raise PolicyConfigError(f"logit_normal_std must be > 0, got {self.logit_normal_std}")

    @property
    def time_law(self) -> dict:
        """The training times' law, as `flows.sample_time` and `flows.sample_meanflow_times` take it."""
        law = {
            "distribution": self.time_distribution,
            "logit_normal_mean": self.logit_normal_mean,
            "logit_normal_std": self.logit_normal_std,
        }
        if self.time_distribution == "ddpm":
            law["alphas_cumprod"] = ddpm_alphas_cumprod(
                self.num_train_timesteps, self.beta_schedule, self.beta_start, self.beta_end
            )
        return law


@cache
def ddpm_alphas_cumprod(
    num_train_timesteps: int, beta_schedule: str, beta_start: float, beta_end: float
) -> torch.Tensor:
    """(num_train_timesteps,) cumulative alphas of diffusers' DDPM schedule, as LeRobot's diffusion trains with it."""
    scheduler = DDPMScheduler(
        num_train_timesteps=num_train_timesteps, beta_schedule=beta_schedule, beta_start=beta_start, beta_end=beta_end
    )
    return scheduler.alphas_cumprod


@dataclass
class ChainedSamplingConfig(GenerativeUnetConfig):
    """What a policy whose sampler can start part-way along its path adds (`common.chained_sampling`): five
    inference-time options of the chunks it draws: four of those `select_action` draws in an episode, and one
    of every chunk.

    Args:
        chain_time: chained sampling: t0 in [0, 1) (0, the default, turns it off). With t0 > 0, every chunk
            `select_action` draws after an episode's first starts at time t0, from (1 - t0) noise + t0 (the
            previous chunk moved `n_action_steps` earlier, onto the new chunk's times, its last action repeated
            to fill the horizon), and its K steps cover [t0, 1]: consecutive chunks keep to the mode the previous
            one chose (as Streaming Flow Policy and OFP start from the previous actions). A direct
            `predict_action_chunk` call is never chained.
        stall_distance: restart after a stall: d >= 0 (0, the default, turns it off). A chunk `select_action`
            draws when the robot state (`observation.state`, normalised) has moved less than d since the
            episode's previous chunk is drawn unchained, from fresh N(0, I) noise at time 0 (at temperature 1,
            whatever `sampling_temperature` is), so that a policy holding its robot in place draws a new plan.
        noise_correlation: correlated prior noise: rho in [0, 1] (0, the default, turns it off). Every chunk
            `select_action` draws after an episode's first starts from rho (the previous chunk's prior noise moved
            `n_action_steps` earlier, onto the new chunk's times) + sqrt(1 - rho^2) (a fresh draw) on the times the
            two chunks share, and from the fresh draw on the last `n_action_steps`: each time's noise keeps its
            law, and with rho = 1 every action time of an episode keeps the one noise draw it first had, so that
            consecutive one-call chunks map nearly the same noise.
        num_candidates: candidates per chunk: N >= 1 (1, the default, turns it off). Every chunk (within
            `select_action` or not) is drawn N times from independent prior noise, as one batch of N per batch
            element, so the network calls per chunk stay K; the one kept is the densest among them
            (`flows.densest` with N // 4 neighbours, N >= 4): a plan that most other draws lie close to, not one
            between modes. Not with `noise_correlation`, which keeps one draw's noise across chunks.
        stall_candidates: candidates after a stall: M >= 1 (1, the default, turns it off; needs `stall_distance`
            > 0). A chunk drawn after a stall is drawn M times from fresh N(0, I) at t = 0, in the same network
            call as the episode's other chunks (the batch grows by M - 1 rows per stalled element), and the one
            whose `n_action_steps` executed actions end farthest from where they begin is kept (`flows.farthest`):
            a policy holding its robot in place takes its most decisive plan. Not with `num_candidates`.
    """

    chain_time: float = 0.0
    stall_distance: float = 0.0
    noise_correlation: float = 0.0
    num_candidates: int = 1
    stall_candidates: int = 1

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.chain_time < 1.0:
            raise PolicyConfigError(f"chain_time must be in [0, 1), got {self.chain_time}")
        if not self.stall_distance >= 0:  # NaN too
            raise PolicyConfigError(f"stall_distance must be >= 0, got {self.stall_distance}")
        if not 0.0 <= self.noise_correlation <= 1.0:
            raise PolicyConfigError(f"noise_correlation must be in [0, 1], got {self.noise_correlation}")
        if self.num_candidates != 1 and not (isinstance(self.num_candidates, int) and self.num_candidates >= 4):
            raise PolicyConfigError(f"num_candidates must be 1 or an integer >= 4, got {self.num_candidates!r}")
        if self.num_candidates > 1 and self.noise_correlation > 0:
            raise PolicyConfigError("num_candidates > 1 does not combine with noise_correlation > 0")
        if not (isinstance(self.stall_candidates, int) and self.stall_candidates >= 1):
            raise PolicyConfigError(f"stall_candidates must be an integer >= 1, got {self.stall_candidates!r}")
        if self.stall_candidates > 1 and not self.stall_distance > 0:
            raise PolicyConfigError("stall_candidates > 1 needs stall_distance > 0 (the stall it acts on)")
        if self.stall_candidates > 1 and self.num_candidates > 1:
            raise PolicyConfigError("stall_candidates > 1 does not combine with num_candidates > 1")
