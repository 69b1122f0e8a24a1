"""Chained sampling, restart after a stall, correlated prior noise and candidates per chunk or after a stall
(`ChainedSamplingConfig`), for any policy whose sampler can start part-way along its path: what `select_action`
keeps between the chunks of an episode, where each chunk starts, and which of its candidates is kept.

A model mixes in `ChainedSamplingModel` before its network's model and provides
`solve(x0 (B, horizon, action_dim), global_cond (B, D), num_steps, t_start: float | (B,)) -> (B, horizon,
action_dim)`, its sampler from time t_start to 1 (`FlowUnetModel`'s Euler steps, `AverageVelocityUnetModel`'s
jumps); its policy subclasses `ChainedSamplingPolicy`.
"""

import torch
from lerobot.utils.constants import OBS_STATE
from torch import Tensor

from lerobot_flowpolicies.common.configuration_unet_policy import ChainedSamplingConfig
from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkModel, UnetChunkPolicy
from lerobot_flowpolicies.flows import broadcast_time, densest, farthest, linear_path


def shifted_chunk(chunk: Tensor, steps: int) -> Tensor:
    """(B, horizon, action_dim) chunk -> the same shape on the times of the chunk drawn `steps` steps later: its
    actions from index `steps` on, moved to the front, the last repeated to fill the horizon."""
    rest = chunk[:, steps:]
    return torch.cat([rest, rest[:, -1:].expand(-1, steps, -1)], dim=1)


def correlated_noise(previous: Tensor, fresh: Tensor, rho: float, steps: int) -> Tensor:
    """(B, horizon, action_dim) prior noise of the chunk drawn `steps` steps after the one whose noise was
    `previous`: rho previous[:, steps:] + sqrt(1 - rho^2) fresh on the times the two share, `fresh` on the last
    `steps`; N(0, T^2 I) when both are independent N(0, T^2 I) draws."""
    shared = rho * previous[:, steps:] + (1.0 - rho**2) ** 0.5 * fresh[:, :-steps]
    return torch.cat([shared, fresh[:, -steps:]], dim=1)


class ChainedSamplingModel(UnetChunkModel):
    """What `select_action` keeps between the chunks of an episode, cleared by the policy's `reset`:
    `previous_chunk`, the last chunk drawn, moved onto the next chunk's times (`shifted_chunk`; with
    `chain_time` > 0), `previous_state`, the robot state (B, state_dim) it was drawn at (with `stall_distance` >
    0), and `previous_noise`, the prior noise it was drawn from (with `noise_correlation` > 0; as drawn, before a
    stall's restart replaces it). `chaining` is set while `select_action` draws a chunk (a direct
    `predict_action_chunk` call is never chained); `state` is the latest robot state of the chunk being drawn."""

    config: ChainedSamplingConfig

    def __init__(self, config: ChainedSamplingConfig):
        super().__init__(config)
        self.previous_chunk: Tensor | None = None
        self.previous_state: Tensor | None = None
        self.previous_noise: Tensor | None = None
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

    @property
    def noise_correlation(self) -> float:
        """rho of correlated prior noise (0: off): the config's `noise_correlation`."""
        return self.config.noise_correlation

    @property
    def num_candidates(self) -> int:
        """Candidates drawn per chunk, the densest kept (1: off): the config's `num_candidates`."""
        return self.config.num_candidates

    @property
    def stall_candidates(self) -> int:
        """Candidates drawn after a stall, the farthest-travelling kept (1: off): the config's `stall_candidates`."""
        return self.config.stall_candidates

    def new_episode(self) -> None:
        self.previous_chunk = self.previous_state = self.previous_noise = None

    def episode_noise(self, x0: Tensor) -> Tensor:
        """The prior noise x0 (B, horizon, action_dim) of the chunk being drawn, correlated with the episode's
        previous chunk's (`correlated_noise`) within `select_action` with `noise_correlation` > 0, and kept."""
        if not (self.chaining and self.noise_correlation > 0):
            return x0
        previous = self.previous_noise
        if previous is not None and previous.shape == x0.shape:
            x0 = correlated_noise(previous, x0, self.noise_correlation, self.config.n_action_steps)
        self.previous_noise = x0
        return x0

    def generate_actions(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        self.state = batch[OBS_STATE][:, -1]
        return super().generate_actions(batch, noise=noise)

    def stalled(self, batch_size: int) -> Tensor | None:
        """(B,) bool for the chunk being drawn: the robot state moved less than `stall_distance` since the
        episode's previous chunk; None when the option is off, outside `select_action` or at an episode's first
        chunk."""
        previous = self.previous_state if self.chaining and self.stall_distance > 0 else None
        if previous is None or previous.shape[0] != batch_size:
            return None
        return (self.state - previous).norm(dim=-1) < self.stall_distance

    def conditional_sample(self, batch_size, global_cond=None, generator=None, noise=None) -> Tensor:
        """(B, horizon, action_dim) chunks; with `num_candidates` N > 1 drawn as B * N candidates (a given `noise`
        is then (B * N, horizon, action_dim), element b's candidates at rows b * N to b * N + N - 1), the densest
        of each element's N kept."""
        n = self.num_candidates
        if noise is not None and noise.shape[0] != batch_size * n:
            rows = batch_size * n
            raise ValueError(f"noise has {noise.shape[0]} rows; {batch_size} chunks of {n} candidates take {rows}")
        x0 = self.episode_noise(self.prior_noise(batch_size * n, generator, noise))
        previous = self.previous_chunk if self.chaining and self.chain_time > 0 else None
        if n > 1:
            global_cond = global_cond.repeat_interleave(n, 0)
            if previous is not None and previous.shape[0] == batch_size:
                previous = previous.repeat_interleave(n, 0)
        t0: float | Tensor = self.chain_time if previous is not None and previous.shape == x0.shape else 0.0
        stalled = self.stalled(batch_size)
        restarting = stalled is not None and bool(stalled.any())
        if restarting:  # unchained, fresh N(0, I) at t = 0 (temperature 1, whatever T)
            stalled = stalled.repeat_interleave(n)
            fresh = torch.randn(x0.shape, dtype=x0.dtype, device=x0.device, generator=generator)
            x0 = torch.where(broadcast_time(stalled, x0), fresh, x0)
            t0 = torch.full((x0.shape[0],), t0, device=x0.device, dtype=x0.dtype).masked_fill(stalled, 0.0)
        if previous is not None and (isinstance(t0, Tensor) or t0 > 0):  # not an episode's first chunk
            t0_rows = torch.as_tensor(t0, device=x0.device, dtype=x0.dtype).expand(x0.shape[0])
            x0, _ = linear_path(x0, previous, t0_rows)
        if restarting and self.stall_candidates > 1:
            actions = self.solve_stall_candidates(x0, global_cond, t0, stalled, generator)
        else:
            actions = self.solve(x0, global_cond, self.config.num_inference_steps, t_start=t0)
        if n > 1:
            actions = densest(actions.unflatten(0, (batch_size, n)), neighbours=n // 4)
        if self.chaining:
            self.previous_chunk = shifted_chunk(actions, self.config.n_action_steps) if self.chain_time > 0 else None
            self.previous_state = self.state if self.stall_distance > 0 else None
        return actions

    def solve_stall_candidates(
        self, x0: Tensor, global_cond: Tensor, t0: Tensor, stalled: Tensor, generator: torch.Generator | None
    ) -> Tensor:
        """The chunks (B, horizon, action_dim) from the starts x0 at times t0 (B,), each stalled element's (stalled:
        (B,) bool) the farthest-travelling of its own and `stall_candidates` - 1 more from fresh N(0, I) at t = 0,
        all in one batch: B + S (M - 1) rows for S stalled elements."""
        rows, more = stalled.nonzero()[:, 0], self.stall_candidates - 1
        fresh = torch.randn((len(rows) * more, *x0.shape[1:]), dtype=x0.dtype, device=x0.device, generator=generator)
        solved = self.solve(
            torch.cat([x0, fresh]),
            torch.cat([global_cond, global_cond[rows].repeat_interleave(more, 0)]),
            self.config.num_inference_steps,
            t_start=torch.cat([t0, t0.new_zeros(len(fresh))]),
        )
        actions, extra = solved[: len(x0)], solved[len(x0) :].unflatten(0, (len(rows), more))
        candidates = torch.cat([actions[rows, None], extra], dim=1)  # (S, M, horizon, action_dim)
        start = self.config.n_obs_steps - 1
        return actions.index_copy(0, rows, farthest(candidates, start, start + self.config.n_action_steps))


class ChainedSamplingPolicy(UnetChunkPolicy):
    """A policy whose model is a `ChainedSamplingModel`: a new episode clears what it keeps between chunks."""

    def reset(self):
        """LeRobot's (observation and action queues), and the chunk and state kept between chunks: a new episode."""
        super().reset()
        self.diffusion.new_episode()

    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """LeRobot's; a chunk it draws is chained to the episode's previous one (`chain_time`), as it follows
        `n_action_steps` executed actions, or restarted from N(0, I) at t = 0 after a stall (`stall_distance`),
        and its prior noise correlated with the previous chunk's (`noise_correlation`)."""
        self.diffusion.chaining = True
        try:
            return super().select_action(batch, noise=noise)
        finally:
            self.diffusion.chaining = False
