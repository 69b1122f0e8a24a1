"""The plugin's policy types: one entry each, read by the model card, the tests and the study.

Importing this module registers every type with LeRobot (each configuration class registers itself with
`PreTrainedConfig.register_subclass`; LeRobot then finds the policy class in the sibling `modeling_*` module and
its processors in `processor_*` by naming convention). LeRobot imports it at start-up through the plugin's entry
module `lerobot_policy_flowpolicies`. A new type is its folder plus one entry in `POLICY_TYPES`.
"""

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.consistency_unet.configuration_consistency_unet import ConsistencyUnetConfig
from lerobot_flowpolicies.dmd_unet.configuration_dmd_unet import DmdUnetConfig
from lerobot_flowpolicies.flow_unet.configuration_flow_unet import FlowUnetConfig
from lerobot_flowpolicies.meanflow_unet.configuration_meanflow_unet import MeanflowUnetConfig
from lerobot_flowpolicies.ofp_unet.configuration_ofp_unet import OfpUnetConfig
from lerobot_flowpolicies.regression_unet.configuration_regression_unet import RegressionUnetConfig
from lerobot_flowpolicies.shortcut_unet.configuration_shortcut_unet import ShortcutUnetConfig


@dataclass(frozen=True)
class PolicyType:
    """A policy type: its `--policy.type` name, its configuration class, what its model card says it is, and for
    a distilled type the config field that names the `flow_unet` checkpoint it trains against (its teacher)."""

    name: str
    config_class: type[PreTrainedConfig]
    description: str
    teacher_field: str | None = None

    def __post_init__(self):
        registered = PreTrainedConfig.get_choice_class(self.name)
        if registered is not self.config_class:
            raise TypeError(f"{self.name!r} is registered to {registered.__name__}, not {self.config_class.__name__}")


POLICY_TYPES: dict[str, PolicyType] = {
    entry.name: entry
    for entry in (
        PolicyType(
            "regression_unet",
            RegressionUnetConfig,
            "Deterministic regression of the action chunk (mean squared error): one UNet call per chunk.",
        ),
        PolicyType(
            "flow_unet",
            FlowUnetConfig,
            "Flow matching (Lipman et al. 2023; Liu et al. 2023): the UNet is a velocity field, and an action chunk "
            "is its Euler solution from Gaussian noise in K steps, K UNet calls per chunk "
            "(`--policy.num_inference_steps=K` at evaluation time).",
        ),
        PolicyType(
            "meanflow_unet",
            MeanflowUnetConfig,
            "MeanFlow (Geng et al. 2025): the UNet predicts the average velocity over a time interval, so one UNet "
            "call turns noise into an action chunk.",
        ),
        PolicyType(
            "shortcut_unet",
            ShortcutUnetConfig,
            "A shortcut model (Frans et al. 2025): the UNet is told its step size and trained so that one step of "
            "size 2d equals two of size d, so one UNet call turns noise into an action chunk "
            "(or K = 2, 4, ... calls with `--policy.num_inference_steps=K`).",
        ),
        PolicyType(
            "dmd_unet",
            DmdUnetConfig,
            "Distribution-matching distillation (DMD, Yin et al. 2024; OneDP, Wang et al. 2025): a one-step generator, "
            "started from a trained flow_unet, learns the teacher's action distribution (a flow_unet's, or LeRobot's "
            "diffusion's) from the difference between the teacher's denoiser and one fitted online to the "
            "generator's own samples; one UNet call per chunk.",
            teacher_field="teacher_path",
        ),
        PolicyType(
            "consistency_unet",
            ConsistencyUnetConfig,
            "Consistency distillation (CTM's local form, as in Consistency Policy, Prasad et al. 2024): a UNet told "
            "where its step ends, started from a trained flow_unet, learns that a jump equals a short Euler step of "
            "its teacher (a flow_unet, or LeRobot's diffusion read as a velocity) followed by its own jump; one UNet "
            "call per chunk (or K with "
            "`--policy.num_inference_steps=K`).",
            teacher_field="teacher_path",
        ),
        PolicyType(
            "ofp_unet",
            OfpUnetConfig,
            "One-Step Flow Policy (OFP, Li, Sun and Chen 2026): a UNet told where its step ends, trained without a "
            "teacher on flow matching, self-consistency across time intervals and self-guidance (the network's "
            "conditional minus unconditional velocity sharpening its jumps towards high-density modes); one UNet "
            "call per chunk (or K with `--policy.num_inference_steps=K`).",
        ),
    )
}
