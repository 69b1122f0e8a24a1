"""LeRobot's `diffusion` policy as a flow teacher: its noise prediction read as a velocity field in this plugin's
time convention (noise at t = 0, data at t = 1), so that a method distilled from a `flow_unet` teacher can be
distilled from DDPM's network instead (`load_flow_teacher`).

A flow state z = (1 - t) x0 + t x1 is the variance-preserving state x = sqrt(a) x1 + sqrt(1 - a) x0 divided by
c = 1 / sqrt(t^2 + (1 - t)^2), with a = (c t)^2. The network sees x at the DDPM timestep k whose
`alphas_cumprod` is a (linear between the scheduler's integer steps, a clamped to their range), predicts the
noise e, and the velocity is x1_hat - e with x1_hat = (x - sqrt(1 - a) e) / sqrt(a), clipped as the scheduler
clips samples. Where the clip leaves x1_hat as it is, Euler steps of this field between the flow times of DDIM's
timesteps are DDIM's (eta = 0) steps: both move along x1_hat - e.
"""

from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionModel, DiffusionPolicy
from torch import Tensor, nn

from lerobot_flowpolicies.common.teacher import kept_teacher, load_teacher
from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetPolicy
from lerobot_flowpolicies.flows import broadcast_time

# The fields a diffusion teacher's config must share with its student's (it has no time_embedding_scale).
DIFFUSION_MATCHING_FIELDS = ("horizon", "n_obs_steps", "input_features", "output_features", "normalization_mapping")


def flow_time_to_vp(t: Tensor) -> tuple[Tensor, Tensor]:
    """(B,) flow times -> (the scale c, alphas_cumprod a), each (B,): c z is the variance-preserving state of the
    flow state z at t, with sqrt(a) data and sqrt(1 - a) noise."""
    c = (t.square() + (1 - t).square()).rsqrt()
    return c, (c * t).square()


def ddpm_timestep(a: Tensor, alphas_cumprod: Tensor) -> Tensor:
    """(B,) alphas_cumprod values within the table's range -> the continuous DDPM timestep k with
    alphas_cumprod[k] = a, linear between integer steps (the table decreases along k)."""
    rising = alphas_cumprod.flip(0)
    j = torch.searchsorted(rising, a.contiguous()).clamp(1, len(rising) - 1)
    low, high = rising[j - 1], rising[j]
    return (len(rising) - 1) - (j - 1 + (a - low) / (high - low))


class DiffusionVelocity(nn.Module):
    """A LeRobot `DiffusionModel` (epsilon prediction) with the interface of `FlowUnetModel` a distilling student
    uses: `encode_observations` and `velocity`."""

    def __init__(self, model: DiffusionModel):
        super().__init__()
        if model.config.prediction_type != "epsilon":
            raise ValueError(f"A diffusion teacher must predict the noise, not {model.config.prediction_type!r}")
        self.model = model
        self.register_buffer("alphas_cumprod", model.noise_scheduler.alphas_cumprod.float().clone(), persistent=False)

    def encode_observations(self, batch: dict[str, Tensor]) -> Tensor:
        """LeRobot's encoder of the diffusion policy: (B, n_obs_steps, ...) observations -> (B, global_cond_dim)."""
        return self.model._prepare_global_conditioning(batch)

    @property
    def unet(self) -> nn.Module:
        """The noise-predicting UNet, where a `FlowUnetModel` keeps its velocity UNet."""
        return self.model.unet

    def vp_state(self, z: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
        """Flow states z (B, horizon, action_dim) at times t (B,) -> (the variance-preserving states x, shaped as z;
        their alphas_cumprod a (B,), clamped to the scheduler's range)."""
        c, a = flow_time_to_vp(t.to(self.alphas_cumprod.dtype))
        return broadcast_time(c, z) * z, a.clamp(self.alphas_cumprod[-1], self.alphas_cumprod[0])

    def vp_noise(self, x: Tensor, a: Tensor, global_cond: Tensor, unet: nn.Module | None) -> Tensor:
        """The noise (B, horizon, action_dim) `unet` (the teacher's if None) predicts at the variance-preserving
        states x (B, horizon, action_dim) of alphas_cumprod a (B,)."""
        unet = self.unet if unet is None else unet
        return unet(x, ddpm_timestep(a, self.alphas_cumprod), global_cond=global_cond)

    def noise(self, z: Tensor, t: Tensor, global_cond: Tensor, unet: nn.Module | None = None) -> Tensor:
        """The noise (B, horizon, action_dim) that `unet` (a UNet of the teacher's shape; the teacher's if None)
        predicts at flow states z (B, horizon, action_dim), times t (B,): the flow path's x0 is its target."""
        return self.vp_noise(*self.vp_state(z, t), global_cond, unet)

    def velocity(self, z: Tensor, t: Tensor, global_cond: Tensor, unet: nn.Module | None = None) -> Tensor:
        """The velocity (B, horizon, action_dim) at flow states z (B, horizon, action_dim), times t (B,), of the
        noise `unet` predicts (the teacher's if None)."""
        x, a = self.vp_state(z, t)
        noise = self.vp_noise(x, a, global_cond, unet)
        a = broadcast_time(a, z)
        x1 = (x - (1 - a).sqrt() * noise) / a.sqrt()
        if self.model.config.clip_sample:
            x1 = x1.clamp(-self.model.config.clip_sample_range, self.model.config.clip_sample_range)
        return x1 - noise


class DiffusionTeacher(nn.Module):
    """A frozen LeRobot `diffusion` policy seen as a flow teacher: its model as a velocity field under the
    attribute `diffusion`, where a `flow_unet` policy keeps its model."""

    def __init__(self, policy: DiffusionPolicy):
        super().__init__()
        self.diffusion = DiffusionVelocity(policy.diffusion)


FLOW_TEACHER_TYPES = (FlowUnetPolicy.name, DiffusionPolicy.name)


def load_flow_teacher(path: str | Path, student_config: PreTrainedConfig) -> FlowUnetPolicy | DiffusionTeacher:
    """The frozen teacher at `path`: a `flow_unet` checkpoint as it is, a `diffusion` one as a `DiffusionTeacher`;
    raises if it is of another type or differs from the student in the fields its type must share."""
    kind = PreTrainedConfig.from_pretrained(path).type
    if kind == DiffusionPolicy.name:
        return DiffusionTeacher(load_teacher(path, DiffusionPolicy, student_config, DIFFUSION_MATCHING_FIELDS))
    if kind != FlowUnetPolicy.name:
        raise TypeError(f"{path} holds a '{kind}' policy; a teacher is one of {FLOW_TEACHER_TYPES}")
    return load_teacher(path, FlowUnetPolicy, student_config)


def flow_network(teacher: FlowUnetPolicy | DiffusionTeacher, flag: str) -> FlowUnetPolicy:
    """`teacher` where it is a `flow_unet` policy, whose network can start a student; raises naming the config's
    field `flag` that gives the student a flow start where it is a diffusion teacher."""
    if isinstance(teacher, DiffusionTeacher):
        raise ValueError(
            "A diffusion teacher's network predicts noise, not a flow's velocity, and cannot start the student: "
            f"set --policy.{flag} to a flow_unet checkpoint"
        )
    return teacher


def training_flow_teacher(
    student: nn.Module, path: str | Path | None, config: PreTrainedConfig, flag: str = "teacher_path"
) -> FlowUnetPolicy | DiffusionTeacher:
    """`load_flow_teacher` of `path` (the config's field `flag`), kept as `teacher.kept_teacher` keeps it."""
    kind = " or ".join(FLOW_TEACHER_TYPES)
    return kept_teacher(student, path, config, flag, kind, lambda: load_flow_teacher(path, config))
