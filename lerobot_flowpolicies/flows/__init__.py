"""Flow-matching math shared by the policies and the toy study, free of LeRobot.

Convention, everywhere in this package: time runs from noise (t = 0) to data (t = 1).
Tensors are batched along dim 0 and may have any trailing shape: `(N, 2)` points or `(B, T, A)` chunks.
"""

from lerobot_flowpolicies.flows.consistency import consistency_target, pseudo_huber, sample_consistency_times
from lerobot_flowpolicies.flows.couplings import COUPLINGS, couple, ot_pairing
from lerobot_flowpolicies.flows.distribution_matching import (
    denoised,
    distribution_matching_direction,
    distribution_matching_loss,
)
from lerobot_flowpolicies.flows.meanflow import meanflow_loss, meanflow_target
from lerobot_flowpolicies.flows.one_step_flow import (
    GUIDANCE_UNITS,
    contraction,
    sample_midpoints,
    self_consistency_target,
    self_guidance_target,
)
from lerobot_flowpolicies.flows.paths import broadcast_time, linear_path
from lerobot_flowpolicies.flows.reductions import per_sample_mean
from lerobot_flowpolicies.flows.samplers import euler, meanflow_sample
from lerobot_flowpolicies.flows.selection import densest, farthest
from lerobot_flowpolicies.flows.shortcut import sample_shortcut_steps, shortcut_target
from lerobot_flowpolicies.flows.time_sampling import TIME_DISTRIBUTIONS, ddpm_times, sample_meanflow_times, sample_time

__all__ = [
    "COUPLINGS",
    "GUIDANCE_UNITS",
    "TIME_DISTRIBUTIONS",
    "broadcast_time",
    "consistency_target",
    "contraction",
    "couple",
    "ddpm_times",
    "denoised",
    "densest",
    "distribution_matching_direction",
    "distribution_matching_loss",
    "euler",
    "farthest",
    "linear_path",
    "meanflow_loss",
    "meanflow_sample",
    "meanflow_target",
    "ot_pairing",
    "per_sample_mean",
    "pseudo_huber",
    "sample_consistency_times",
    "sample_meanflow_times",
    "sample_midpoints",
    "sample_shortcut_steps",
    "sample_time",
    "self_consistency_target",
    "self_guidance_target",
    "shortcut_target",
]
