"""LeRobot's diffusion policy with the generative head left open: the one place the plugin touches LeRobot's
internals.

`UnetChunkModel` subclasses LeRobot's `DiffusionModel`: it keeps its observation encoder (exposed as
`encode_observations`), its `DiffusionConditionalUnet1d` and `generate_actions` (which cuts the `n_action_steps`
chunk), and a subclass replaces `compute_loss` and `conditional_sample`. `UnetChunkPolicy` subclasses LeRobot's
`DiffusionPolicy`, so observation queues, action chunking and `select_action` are LeRobot's own; the model stays
under the attribute `diffusion` because those methods call it there.

The LeRobot names this depends on, for an upgrade to check (lerobot.policies.diffusion):
- `DiffusionConfig`: its fields and `__post_init__` (`common.configuration_unet_policy`);
- `DiffusionModel.__init__` (builds `unet`, the encoder and a noise scheduler we do not use),
  `_prepare_global_conditioning`, `generate_actions`, `conditional_sample`'s signature, `compute_loss`;
- `DiffusionConditionalUnet1d.forward(x, timestep, global_cond)` and its `diffusion_step_encoder`
  (`common.modeling_average_velocity_unet` replaces it);
- `DiffusionPolicy.select_action`, `predict_action_chunk`, `reset`, `forward` and its `_queues`;
  `UnetChunkPolicy.__init__` calls `PreTrainedPolicy.__init__` and not `DiffusionPolicy.__init__`, which would
  build a second, unused `DiffusionModel` (and draw its initial weights from the same random stream);
- `make_diffusion_pre_post_processors` (each type's `processor_*`).
"""

from pathlib import Path

import torch
import torch.nn.functional as F  # noqa: N812
from huggingface_hub import ModelCard
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.diffusion.modeling_diffusion import DiffusionModel, DiffusionPolicy
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import OBS_PREFIX
from torch import Tensor

from lerobot_flowpolicies.common.configuration_unet_policy import UnetPolicyConfig
from lerobot_flowpolicies.common.model_card import dataset_card_fields, make_model_card
from lerobot_flowpolicies.common.nfe import UnetCallCounter


def check_finite_observations(batch: dict[str, Tensor]) -> None:
    """Raise if an observation tensor holds NaN or inf: an action computed from it would be garbage."""
    for key, value in batch.items():
        if key.startswith(OBS_PREFIX) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise ValueError(f"Observation {key!r} holds non-finite values (NaN or inf); no action is computed from it")


# What gym-pusht's observation types give a policy (LeRobot's pusht env), to name the one a policy needs.
PUSHT_OBS_TYPES = {
    "environment_state_agent_pos": ("observation.environment_state", "observation.state"),
    "pixels_agent_pos": ("observation.image", "observation.state"),
}


class MissingObservationError(KeyError):
    """An observation the policy was trained on is not in the batch; the message says which, and the fix."""

    def __str__(self) -> str:  # KeyError's own would print the message quoted, with its newlines escaped
        return str(self.args[0])


def check_input_features(batch: dict[str, Tensor], config: UnetPolicyConfig) -> None:
    """Raise `MissingObservationError` naming the observations the policy needs that `batch` lacks, the ones it
    was trained on, and (for Push-T's features) the `--env.obs_type` that provides them."""
    missing = [key for key in config.input_features if key not in batch]
    if not missing:
        return
    trained = sorted(config.input_features)
    given = sorted(key for key in batch if key.startswith(OBS_PREFIX))
    fix = [f"--env.obs_type={t}" for t, keys in PUSHT_OBS_TYPES.items() if set(trained) <= set(keys)]
    hint = f"; on Push-T, evaluate it with {fix[0]}" if fix else ""
    raise MissingObservationError(
        f"This {config.type} policy was trained on {', '.join(trained)}, but the observation lacks "
        f"{', '.join(missing)} (it holds {', '.join(given) or 'none'}){hint}"
    )


class UnetChunkModel(DiffusionModel):
    """Observation encoder + UNet from LeRobot; counts the UNet calls of each generated chunk (`unet_calls`)."""

    def __init__(self, config: UnetPolicyConfig):
        super().__init__(config)
        self.unet_calls = UnetCallCounter(self.unet)

    def generate_actions(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        self.unet_calls.reset()
        return super().generate_actions(batch, noise=noise)

    def encode_observations(self, batch: dict[str, Tensor]) -> Tensor:
        """The batch's (B, n_obs_steps, ...) observations -> (B, global_cond_dim), the UNet's condition: LeRobot's
        encoder (agent state, keypoints, ResNet18 image features), unchanged."""
        return self._prepare_global_conditioning(batch)

    def unet_time(self, t: Tensor) -> Tensor:
        """(B,) continuous time in [0, 1] -> the UNet's timestep input."""
        return t * self.config.time_embedding_scale

    def prior_noise(
        self, batch_size: int, generator: torch.Generator | None = None, noise: Tensor | None = None
    ) -> Tensor:
        """`noise` if given, else a (B, horizon, action_dim) normal draw with std `config.sampling_temperature`."""
        if noise is not None:
            return noise
        param = next(self.parameters())
        shape = (batch_size, self.config.horizon, self.config.action_feature.shape[0])
        draw = torch.randn(shape, dtype=param.dtype, device=param.device, generator=generator)
        return draw * self.config.sampling_temperature

    def padding_mask(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B, horizon, 1): 1 for real actions, 0 for copy-padded ones; None unless the config masks padding."""
        if not self.config.do_mask_loss_for_padding:
            return None
        return (~batch["action_is_pad"]).unsqueeze(-1).float()

    def mse(self, prediction: Tensor, target: Tensor, batch: dict[str, Tensor]) -> Tensor:
        """Mean squared error over the (B, horizon, action_dim) elements that are not padding."""
        squared_error = F.mse_loss(prediction, target, reduction="none")
        mask = self.padding_mask(batch)
        if mask is None:
            return squared_error.mean()
        mask = mask.expand_as(squared_error)
        return (squared_error * mask).sum() / mask.sum().clamp_min(1)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        raise NotImplementedError

    def conditional_sample(
        self,
        batch_size: int,
        global_cond: Tensor | None = None,
        generator: torch.Generator | None = None,
        noise: Tensor | None = None,
    ) -> Tensor:
        """(B, horizon, action_dim) normalized actions for the (B, global_cond_dim) condition."""
        raise NotImplementedError


class UnetChunkPolicy(DiffusionPolicy):
    """A LeRobot `DiffusionPolicy` whose model is `model_class`. Subclasses set `config_class`, `name`,
    `model_class`."""

    model_class: type[UnetChunkModel]

    def __init__(self, config: UnetPolicyConfig, **kwargs):
        PreTrainedPolicy.__init__(self, config)
        config.validate_features()
        self._queues = None
        self.diffusion = self.model_class(config)
        self.reset()

    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """LeRobot's, after checking that the observation is complete and finite: every observation enters the
        queue here."""
        check_input_features(batch, self.config)
        check_finite_observations(batch)
        return super().select_action(batch, noise=noise)

    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """LeRobot's, after checking that the observation is complete and finite."""
        check_input_features(batch, self.config)
        check_finite_observations(batch)
        return super().predict_action_chunk(batch, noise=noise)

    def generate_model_card(
        self,
        dataset_repo_id: str,
        model_type: str,
        license: str | None,
        tags: list[str] | None,
        cfg: TrainPipelineConfig | None = None,
        dataset_meta: LeRobotDatasetMetadata | None = None,
    ) -> ModelCard:
        """The card `push_model_to_hub` uploads: this plugin's (see `model_card`), not LeRobot's."""
        training = None if cfg is None else {"steps": cfg.steps, "batch_size": cfg.batch_size, "seed": cfg.seed}
        dataset = None if dataset_meta is None else dataset_card_fields(dataset_meta)
        return make_model_card(
            self.config,
            dataset_repo_id,
            license=license,
            tags=tags,
            training=training,
            dataset=dataset,
            env=None if cfg is None else cfg.env,
        )

    @property
    def nfe_per_chunk(self) -> int:
        """UNet calls made for the last action chunk."""
        return self.diffusion.unet_calls.calls

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, config: PreTrainedConfig | None = None, **kwargs):
        """LeRobot's loader, checking that a local checkpoint is complete and of this policy type, and
        loading its weights strictly (LeRobot's default ignores missing and unexpected keys)."""
        path = Path(pretrained_name_or_path)
        if path.is_dir():
            missing = [name for name in ("config.json", "model.safetensors") if not (path / name).is_file()]
            if missing:
                raise FileNotFoundError(f"{path} is not a complete {cls.name} checkpoint: missing {', '.join(missing)}")
        if config is None:
            config = PreTrainedConfig.from_pretrained(pretrained_name_or_path, **kwargs)
        if not isinstance(config, cls.config_class):
            raise TypeError(f"{pretrained_name_or_path} holds a '{config.type}' policy, not a '{cls.name}' policy")
        kwargs.setdefault("strict", True)
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)
