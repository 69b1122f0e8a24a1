"""Flow-matching policy: the UNet is a velocity field, actions are its Euler ODE solution from noise.

Training (Lipman et al. 2023, Alg. 1): x0 ~ N(0, I), x1 = action chunk, a coupling between them (for reflow,
x1 is the teacher's ODE solution from x0: online, or a pair drawn once, see `reflow_pairs`), t ~ p(t),
x_t = (1 - t) x0 + t x1, loss ||v(x_t, t | o) - (x1 - x0)||^2.
Inference (Alg. 2): K Euler steps from x0 ~ N(0, T^2 I), T = `sampling_temperature` (1 by default); chained
(`chain_time` t0 > 0, the chunks `select_action` draws in an episode), from (1 - t0) x0 + t0 (the previous chunk
moved onto the new one's times) at time t0; after a stall (`stall_distance`), from fresh N(0, I) at time 0.
"""

import torch
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkModel, UnetChunkPolicy
from lerobot_flowpolicies.common.reflow_pairs import ReflowPairs
from lerobot_flowpolicies.common.teacher import load_teacher, off_tree
from lerobot_flowpolicies.flow_unet.configuration_flow_unet import FlowUnetConfig
from lerobot_flowpolicies.flows import broadcast_time, couple, euler, linear_path, sample_time


def shifted_chunk(chunk: Tensor, steps: int) -> Tensor:
    """(B, horizon, action_dim) chunk -> the same shape on the times of the chunk drawn `steps` steps later: its
    actions from index `steps` on, moved to the front, the last repeated to fill the horizon."""
    rest = chunk[:, steps:]
    return torch.cat([rest, rest[:, -1:].expand(-1, steps, -1)], dim=1)


class FlowUnetModel(UnetChunkModel):
    """What `select_action` keeps between the chunks of an episode, cleared by the policy's `reset`:
    `previous_chunk`, the last chunk drawn, moved onto the next chunk's times (`shifted_chunk`; with
    `chain_time` > 0), and `previous_state`, the robot state (B, state_dim) it was drawn at (with
    `stall_distance` > 0). `chaining` is set while `select_action` draws a chunk (a direct
    `predict_action_chunk` call is never chained); `state` is the latest robot state of the chunk being drawn."""

    config: FlowUnetConfig

    def __init__(self, config: FlowUnetConfig):
        super().__init__(config)
        self.previous_chunk: Tensor | None = None
        self.previous_state: Tensor | None = None
        self.state: Tensor | None = None
        self.chaining = False

    @property
    def chain_time(self) -> float:
        """t0 of chained sampling (0: off): the config's `chain_time`."""
        return self.config.chain_time

    @property
    def stall_distance(self) -> float:
        """The robot-state distance below which a chunk restarts from t = 0 (0: off): the config's."""
        return self.config.stall_distance

    def new_episode(self) -> None:
        self.previous_chunk = self.previous_state = None

    def velocity(self, x: Tensor, t: Tensor, global_cond: Tensor) -> Tensor:
        """x (B, horizon, action_dim), t (B,), global_cond (B, D) -> velocity (B, horizon, action_dim)."""
        return self.unet(x, self.unet_time(t), global_cond=global_cond)

    def solve(self, x0: Tensor, global_cond: Tensor, num_steps: int, t_start: float | Tensor = 0.0) -> Tensor:
        return euler(lambda x, t: self.velocity(x, t, global_cond), x0, num_steps, t_start=t_start)

    def generate_actions(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        self.state = batch[OBS_STATE][:, -1]
        return super().generate_actions(batch, noise=noise)

    def stalled(self, x0: Tensor) -> Tensor | None:
        """(B,) bool for the chunk drawn from x0 (B, horizon, action_dim): the robot state moved less than
        `stall_distance` since the episode's previous chunk; None when the option is off, outside
        `select_action` or at an episode's first chunk."""
        previous = self.previous_state if self.chaining and self.stall_distance > 0 else None
        if previous is None or previous.shape[0] != x0.shape[0]:
            return None
        return (self.state - previous).norm(dim=-1) < self.stall_distance

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None) -> Tensor:
        x0 = self.prior_noise(batch_size, generator, noise)
        previous = self.previous_chunk if self.chaining and self.chain_time > 0 else None
        t0: float | Tensor = self.chain_time if previous is not None and previous.shape == x0.shape else 0.0
        stalled = self.stalled(x0)
        if stalled is not None and stalled.any():  # unchained, fresh N(0, I) at t = 0 (temperature 1, whatever T)
            fresh = torch.randn(x0.shape, dtype=x0.dtype, device=x0.device, generator=generator)
            x0 = torch.where(broadcast_time(stalled, x0), fresh, x0)
            t0 = torch.full((batch_size,), t0, device=x0.device, dtype=x0.dtype).masked_fill(stalled, 0.0)
        if previous is not None and (isinstance(t0, Tensor) or t0 > 0):  # not an episode's first chunk
            x0, _ = linear_path(x0, previous, torch.as_tensor(t0, device=x0.device, dtype=x0.dtype).expand(batch_size))
        actions = self.solve(x0, global_cond, self.config.num_inference_steps, t_start=t0)
        if self.chaining:
            self.previous_chunk = shifted_chunk(actions, self.config.n_action_steps) if self.chain_time > 0 else None
            self.previous_state = self.state if self.stall_distance > 0 else None
        return actions

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        global_cond = self.encode_observations(batch)
        x1 = batch[ACTION]
        x0 = torch.randn_like(x1)
        if self.config.reflow_pairs_path is not None:
            x0, x1 = self.reflow_pair(batch["index"])
        elif self.config.reflow_teacher_path is not None:
            x1 = self.reflow_teacher().diffusion.teacher_actions(batch, x0, self.config.reflow_teacher_steps)
        else:
            x0 = couple(x0, x1, self.config.coupling)
        t = sample_time(x1.shape[0], **self.config.time_law, device=x1.device)
        x_t, target = linear_path(x0, x1, t)
        return self.mse(self.velocity(x_t, t, global_cond), target, batch)

    @torch.no_grad()
    def teacher_actions(self, batch: dict[str, Tensor], x0: Tensor, num_steps: int) -> Tensor:
        """As a reflow teacher: the ODE solution from x0 (B, horizon, action_dim) for the batch's observations."""
        return self.solve(x0, self.encode_observations(batch), num_steps)

    def reflow_pair(self, index: Tensor) -> tuple[Tensor, Tensor]:
        """(x0, x1), each (B, horizon, action_dim): for each frame index (B,), one of its pairs in the
        `reflow_pairs_path` table, at random (the table is opened on first use)."""
        config = self.config
        table = off_tree(
            self, "_reflow_pairs", lambda: ReflowPairs(config.reflow_pairs_path, config.horizon, config.n_obs_steps)
        )
        return table.pick(index, next(self.parameters()).device)

    def reflow_teacher(self) -> "FlowUnetPolicy":
        """The frozen `reflow_teacher_path` teacher, loaded on first use and moved to the student's device."""
        teacher = off_tree(
            self, "_reflow_teacher", lambda: load_teacher(self.config.reflow_teacher_path, FlowUnetPolicy, self.config)
        )
        return teacher.to(next(self.parameters()).device).eval()


class FlowUnetPolicy(UnetChunkPolicy):
    config_class = FlowUnetConfig
    name = "flow_unet"
    model_class = FlowUnetModel

    def reset(self):
        """LeRobot's (observation and action queues), and the chunk and state kept between chunks: a new episode."""
        super().reset()
        self.diffusion.new_episode()

    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """LeRobot's; a chunk it draws is chained to the episode's previous one (`chain_time`), as it follows
        `n_action_steps` executed actions, or restarted from N(0, I) at t = 0 after a stall (`stall_distance`)."""
        self.diffusion.chaining = True
        try:
            return super().select_action(batch, noise=noise)
        finally:
            self.diffusion.chaining = False
