"""Distribution-matching distillation of a `flow_unet` or LeRobot `diffusion` teacher into a one-step generator
(DMD; OneDP).

The generator is a flow model sampled with one Euler step, x = z + v(z, 0 | o), z ~ N(0, T^2 I): one UNet call per
chunk, and its weights start as a `flow_unet` checkpoint's (`generator_init_path`, else a `flow_unet` teacher's).
A second UNet, the "fake" network, starts as the teacher's and is trained with the teacher's own loss on the
generator's own samples, so that it tracks their distribution. Each training step, on a batch of observations o:

    x = G(z | o);  t ~ U(dmd_time_min, dmd_time_max);  x_t = (1 - t) eps + t x
    generator: descend w (D_fake(x_t, t) - D_real(x_t, t)) at x   (`flows.distribution_matching`)
    fake:      ||v_fake(x_t', t' | o) - (x.detach() - eps')||^2   (flow matching on x.detach())
               ||e_fake(x_t', t' | o) - eps'||^2                   (DDPM's noise loss, for a diffusion teacher)

A diffusion teacher and its fake network are read as velocity fields (`common.diffusion_teacher`): both predict
noise, at the DDPM timestep of x_t's signal-to-noise ratio.

Both denoisers see the observation through the teacher's frozen encoder, so that at the start, where the fake UNet
is the teacher's, the two agree exactly: the gradient starts at zero and grows as the fake UNet follows the generator.

The two losses are summed; they reach disjoint parameters, which `get_optim_params` gives separate learning rates.
The batch's demonstrated actions are never used: the teacher is the only source of the action distribution. The
fake UNet is part of the checkpoint (so that `--resume` continues it) and is never called at inference.
"""

import copy

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_flowpolicies.common.diffusion_teacher import (
    DiffusionTeacher,
    DiffusionVelocity,
    flow_network,
    training_flow_teacher,
)
from lerobot_flowpolicies.common.teacher import load_start_weights, load_teacher
from lerobot_flowpolicies.dmd_unet.configuration_dmd_unet import DmdUnetConfig
from lerobot_flowpolicies.flow_unet.modeling_flow_unet import FlowUnetModel, FlowUnetPolicy
from lerobot_flowpolicies.flows import (
    distribution_matching_direction,
    distribution_matching_loss,
    linear_path,
    sample_time,
)


class DmdUnetModel(FlowUnetModel):
    config: DmdUnetConfig
    chain_time = 0.0  # the generator is trained at t = 0 alone: no chained sampling
    stall_distance = 0.0  # and no restart, correlated noise or candidates, which its config does not offer
    noise_correlation = 0.0
    num_candidates = 1
    stall_candidates = 1

    def __init__(self, config: DmdUnetConfig):
        super().__init__(config)
        self.fake_unet = copy.deepcopy(self.unet)  # the same network; its weights are set by `warm_start`
        self.fake_unet._forward_hooks.clear()  # the copied NFE counter's hook: inference counts `unet` calls only
        # set once the generator and the fake UNet hold their starting weights; saved, so a resumed run keeps its own
        self.register_buffer("warm_started", torch.tensor(False))

    def fake_velocity(self, x: Tensor, t: Tensor, global_cond: Tensor) -> Tensor:
        """The fake velocity, read as the teacher's network is: x (B, horizon, action_dim), t (B,), global_cond
        (B, D) -> (B, horizon, action_dim)."""
        return self.teacher().diffusion.velocity(x, t, global_cond, unet=self.fake_unet)

    def fake_loss(self, x: Tensor, global_cond: Tensor) -> Tensor:
        """The teacher's own loss of the fake network on the generated chunks x (B, horizon, action_dim), detached:
        flow matching's velocity error, or for a diffusion teacher DDPM's noise error."""
        t = sample_time(x.shape[0], **self.config.time_law, device=x.device)
        noise = torch.randn_like(x)
        x_t, target = linear_path(noise, x.detach(), t)
        teacher = self.teacher().diffusion
        if isinstance(teacher, DiffusionVelocity):
            return F.mse_loss(teacher.noise(x_t, t, global_cond, unet=self.fake_unet), noise)
        return F.mse_loss(self.fake_velocity(x_t, t, global_cond), target)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        self.warm_start()
        config = self.config
        global_cond = self.encode_observations(batch)
        z = torch.randn_like(batch[ACTION])
        x = self.solve(z, global_cond, 1)
        teacher = self.teacher().diffusion
        with torch.no_grad():
            teacher_cond = teacher.encode_observations(batch)
        t = config.dmd_time_min + (config.dmd_time_max - config.dmd_time_min) * torch.rand_like(z[:, 0, 0])
        direction = distribution_matching_direction(
            x,
            lambda x_t, s: teacher.velocity(x_t, s, teacher_cond),
            lambda x_t, s: self.fake_velocity(x_t, s, teacher_cond),
            t,
            torch.randn_like(x),
        )
        return distribution_matching_loss(x, direction) + self.fake_loss(x, teacher_cond)

    def teacher(self) -> FlowUnetPolicy | DiffusionTeacher:
        """The frozen `teacher_path` teacher, loaded on first use and moved to the generator's device."""
        return training_flow_teacher(self, self.config.teacher_path, self.config)

    @torch.no_grad()
    def warm_start(self) -> None:
        """Once per run, before its first step: the generator (UNet and observation encoder) takes the weights of
        `generator_init_path` (else a `flow_unet` teacher's), the fake UNet the teacher's UNet's. Copied in place,
        so the optimizer built before keeps its parameters."""
        if self.warm_started:
            return
        teacher = self.teacher()
        path = self.config.generator_init_path
        init = (
            flow_network(teacher, "generator_init_path")
            if path is None
            else load_teacher(path, FlowUnetPolicy, self.config)
        )
        load_start_weights(self, init.diffusion.state_dict(), ("fake_unet.", "warm_started"), "generator")
        load_start_weights(self.fake_unet, teacher.diffusion.unet.state_dict(), (), "fake UNet")
        self.warm_started.fill_(True)


class DmdUnetPolicy(FlowUnetPolicy):
    config_class = DmdUnetConfig
    name = "dmd_unet"
    model_class = DmdUnetModel

    def get_optim_params(self) -> list[dict]:
        """Two parameter groups: the generator's (UNet and encoder) at `optimizer_lr`, the fake UNet's at
        `optimizer_lr * fake_lr_scale`."""
        fake = list(self.diffusion.fake_unet.parameters())
        fake_ids = {id(p) for p in fake}
        generator = [p for p in self.diffusion.parameters() if id(p) not in fake_ids]
        return [
            {"params": generator},
            {"params": fake, "lr": self.config.optimizer_lr * self.config.fake_lr_scale},
        ]
