from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import ChainedSamplingConfig, PolicyConfigError
from lerobot_flowpolicies.flows import COUPLINGS


@PreTrainedConfig.register_subclass("flow_unet")
@dataclass
class FlowUnetConfig(ChainedSamplingConfig):
    """Flow matching (Lipman et al. 2023; Liu et al. 2023) with LeRobot's diffusion UNet.

    Args:
        num_inference_steps: Euler steps K per action chunk (= NFE); change it at eval time with
            `--policy.num_inference_steps=1`.
        time_distribution, logit_normal_mean, logit_normal_std: how training times t are drawn
            (`GenerativeUnetConfig`).
        coupling: `independent` pairs each action chunk with fresh noise. `minibatch_ot` re-orders the
            batch's noise by POT's exact plan between noise and action chunks. Each chunk keeps its own
            observation, so the plan is computed across observations: the noise a chunk gets then depends
            on the other chunks of the batch, and the learned flow is no longer exactly a transport of
            N(0, I) to p(action | observation); it straightens paths at the price of that bias.
        reflow_teacher_path: a trained `flow_unet` checkpoint (a `pretrained_model` folder). If set, every
            training chunk is replaced by the teacher's ODE solution from the training noise for the same
            observation (`reflow_teacher_steps` Euler steps), and the student learns that straight path
            (Liu et al. 2023, reflow). The teacher is frozen, in eval mode, and never part of the
            student's parameters or checkpoint.
        reflow_pairs_path: instead of an online teacher, a table of (noise, teacher ODE solution) pairs for
            every frame of the training dataset, drawn once by `lerobot-flowpolicies-reflow-pairs` (Liu et
            al.'s fixed coupling); each training window takes one of its frame's pairs at random, and a step
            costs what a flow-matching step does.
        chain_time, stall_distance: chained sampling and restart after a stall (`ChainedSamplingConfig`).

    The teacher and the pairs table are opened where training first needs them, never when a config is
    parsed: a reflowed student loads and evaluates on any machine, from the Hub too, without either.
    """

    num_inference_steps: int | None = 10
    coupling: str = "independent"
    reflow_teacher_path: str | None = None
    reflow_teacher_steps: int = 10
    reflow_pairs_path: str | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.coupling not in COUPLINGS:
            raise PolicyConfigError(f"Unknown coupling {self.coupling!r}; choose one of {COUPLINGS}")
        if self.reflow_teacher_path is not None and self.reflow_pairs_path is not None:
            raise PolicyConfigError(
                "Set one of reflow_teacher_path (online teacher) and reflow_pairs_path (fixed pairs)"
            )
        if self.reflow_teacher_steps < 1:
            raise PolicyConfigError(f"reflow_teacher_steps must be >= 1, got {self.reflow_teacher_steps}")
