"""Consistency distillation of a `flow_unet` or LeRobot `diffusion` teacher into a UNet told where its step ends
(CTM's local form).

The student is `AverageVelocityUnetModel`'s network u(z, t, t_end), sampled in K equal jumps (one UNet call per
jump). Its weights start as a `flow_unet` checkpoint's (`student_init_path`, else the teacher's), with the new
input for the jump's length at zero: its first jumps are Euler steps of that checkpoint's velocity. Each
training step, on a batch of B chunks x1 with noise x0 and z = (1 - t) x0 + t x1:

    the first round(B * consistency_fraction) samples: t ~ U[0, 1), t_end ~ U[t, 1], target the teacher's Euler
        step of length teacher_step followed by the student's own jump to t_end (`flows.consistency`);
    the others: t from `time_distribution`, t_end = t, target x1 - x0 (flow matching: the teacher-free part);
    loss: the pseudo-Huber distance between u(z, t, t_end) and the targets on the consistency rows, and
        `flow_matching_loss` on the others, averaged over the batch, in one UNet call.

The teacher sees the observation through its own frozen encoder; a `diffusion` teacher's noise prediction gives its
velocity (`common.diffusion_teacher`). The targets are built with the trained weights
(no EMA, as LeRobot's diffusion training keeps none). Inference: K equal jumps from noise to data, or, chained
(`chain_time` t0), over [t0, 1] from the previous chunk (`common.chained_sampling`).
"""

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.chained_sampling import ChainedSamplingModel, ChainedSamplingPolicy
from lerobot_flowpolicies.common.diffusion_teacher import DiffusionTeacher, flow_network, training_flow_teacher
from lerobot_flowpolicies.common.flow_start import FlowStartedUnetModel
from lerobot_flowpolicies.consistency_unet.configuration_consistency_unet import ConsistencyUnetConfig
from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetPolicy
from lerobot_flowpolicies.flows import (
    consistency_target,
    linear_path,
    per_sample_mean,
    pseudo_huber,
    sample_consistency_times,
    sample_time,
)


class ConsistencyUnetModel(ChainedSamplingModel, FlowStartedUnetModel):
    config: ConsistencyUnetConfig

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        self.warm_start()
        config = self.config
        global_cond = self.encode_observations(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        n = max(1, round(x1.shape[0] * config.consistency_fraction))
        t_jump, t_end_jump = sample_consistency_times(n, device=x1.device)
        t_flow = sample_time(x1.shape[0] - n, **config.time_law, device=x1.device)
        t, t_end = torch.cat([t_jump, t_flow]), torch.cat([t_end_jump, t_flow])
        z, target = linear_path(x0, x1, t)
        teacher = self.teacher().diffusion
        with torch.no_grad():
            teacher_cond = teacher.encode_observations(batch)[:n]
        target = target.clone()
        target[:n] = consistency_target(
            lambda z_, s: teacher.velocity(z_, s, teacher_cond),
            lambda z_, s, s_end: self.average_velocity(z_, s, s_end, global_cond[:n]),
            z[:n],
            t_jump,
            t_end_jump,
            config.teacher_step,
        )
        prediction = self.average_velocity(z, t, t_end, global_cond)
        mean_squared = per_sample_mean((prediction - target).pow(2), self.padding_mask(batch))
        huber = torch.arange(x1.shape[0], device=x1.device) < n  # the consistency rows
        if config.flow_matching_loss == "pseudo_huber":
            huber = torch.ones_like(huber)
        return torch.where(huber, pseudo_huber(mean_squared, config.huber_c), mean_squared).mean()

    def teacher(self) -> FlowUnetPolicy | DiffusionTeacher:
        """The frozen `teacher_path` teacher, loaded on first use and moved to the student's device."""
        return training_flow_teacher(self, self.config.teacher_path, self.config)

    def start_policy(self) -> FlowUnetPolicy:
        """The student's start: the `student_init_path` checkpoint, else a `flow_unet` teacher."""
        return super().start_policy() or flow_network(self.teacher(), "student_init_path")


class ConsistencyUnetPolicy(ChainedSamplingPolicy):
    config_class = ConsistencyUnetConfig
    name = "consistency_unet"
    model_class = ConsistencyUnetModel
