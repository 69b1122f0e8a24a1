from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_flowpolicies.common.configuration_unet_policy import GenerativeUnetConfig, PolicyConfigError
from lerobot_flowpolicies.flows import COUPLINGS


@PreTrainedConfig.register_subclass("flow_unet")
@dataclass
class FlowUnetConfig(GenerativeUnetConfig):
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
        chain_time: chained sampling, an inference-time option: t0 in [0, 1) (0, the default, turns it
            off). With t0 > 0, every chunk `select_action` draws after an episode's first starts its ODE at
            time t0, from (1 - t0) noise + t0 (the previous chunk moved `n_action_steps` earlier, onto the new
            chunk's times, its last action repeated to fill the horizon), and its K Euler steps cover [t0, 1]:
            consecutive chunks keep to the mode the previous one chose (as Streaming Flow Policy and OFP start
            from the previous actions). A direct `predict_action_chunk` call is never chained.
        stall_distance: restart after a stall, an inference-time option: d >= 0 (0, the default, turns it
            off). A chunk `select_action` draws when the robot state (`observation.state`, normalised) has
            moved less than d since the episode's previous chunk is drawn unchained, from fresh N(0, I) noise
            at time 0 (at temperature 1, whatever `sampling_temperature` is), so that a policy holding its robot
            in place draws a new plan.

    The teacher and the pairs table are opened where training first needs them, never when a config is
    parsed: a reflowed student loads and evaluates on any machine, from the Hub too, without either.
    """

    num_inference_steps: int | None = 10
    coupling: str = "independent"
    reflow_teacher_path: str | None = None
    reflow_teacher_steps: int = 10
    reflow_pairs_path: str | None = None
    chain_time: float = 0.0
    stall_distance: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        if self.coupling not in COUPLINGS:
            raise PolicyConfigError(f"Unknown coupling {self.coupling!r}; choose one of {COUPLINGS}")
        if self.reflow_teacher_path is not None and self.reflow_pairs_path is not None:
            raise PolicyConfigError(
                "Set one of reflow_teacher_path (online teacher) and reflow_pairs_path (fixed pairs)"
            )
        if not 0.0 <= self.chain_time < 1.0:
            raise PolicyConfigError(f"chain_time must be in [0, 1), got {self.chain_time}")
        if not self.stall_distance >= 0:  # NaN too
            raise PolicyConfigError(f"stall_distance must be >= 0, got {self.stall_distance}")
        if self.reflow_teacher_steps < 1:
            raise PolicyConfigError(f"reflow_teacher_steps must be >= 1, got {self.reflow_teacher_steps}")
