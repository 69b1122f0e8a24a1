"""What a student uses from a trained policy during training, and only then.

A teacher (a trained checkpoint) or a table drawn from one is opened where training first needs it, never when a
config is parsed, so that a student loads and evaluates on any machine, from the Hub too, without it. It is kept
out of the student's module tree: not in its parameters, state dict, optimizer or DDP wrapper.
"""

from collections.abc import Callable
from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

# The fields a teacher's config must share with its student's for its actions to be the student's targets.
TEACHER_MATCHING_FIELDS = (
    "horizon",
    "n_obs_steps",
    "input_features",
    "output_features",
    "normalization_mapping",
    "time_embedding_scale",
)


def off_tree[T](module: nn.Module, name: str, make: Callable[[], T]) -> T:
    """`module`'s attribute `name`, made by `make()` on first use and stored in the instance's `__dict__`, where
    `nn.Module` never registers it (a module stored there is not a submodule)."""
    if name not in module.__dict__:
        module.__dict__[name] = make()
    return module.__dict__[name]


def load_teacher(
    path: str | Path,
    policy_class: type[PreTrainedPolicy],
    student_config: PreTrainedConfig,
    matching_fields: tuple[str, ...] = TEACHER_MATCHING_FIELDS,
) -> PreTrainedPolicy:
    """The `policy_class` checkpoint at `path`, frozen (no gradients) and in eval mode; raises if it is of another
    type or differs from the student in one of `matching_fields`."""
    config = PreTrainedConfig.from_pretrained(path)
    if config.type != policy_class.name:
        raise TypeError(f"{path} holds a '{config.type}' policy, not a '{policy_class.name}' policy")
    for name in matching_fields:
        if getattr(config, name) != getattr(student_config, name):
            raise ValueError(
                f"Teacher and student differ in {name}: {getattr(config, name)} vs {getattr(student_config, name)}"
            )
    teacher = policy_class.from_pretrained(path, config=config)
    teacher.requires_grad_(False)
    return teacher.eval()


def kept_teacher[T: nn.Module](
    student: nn.Module, path: str | Path | None, config: PreTrainedConfig, flag: str, kind: str, load: Callable[[], T]
) -> T:
    """The teacher `load()` opens from `path` (the config's field `flag`), on `student`'s first call, kept off its
    module tree (as `_teacher` for `teacher_path`, `_reflow_teacher` for `reflow_teacher_path`), moved to its
    device and in eval mode; raises naming the flag and the teacher's `kind` where `path` is None."""
    if path is None:
        raise ValueError(f"{config.type} trains against a {kind} teacher: set --policy.{flag}")
    teacher = off_tree(student, "_" + flag.removesuffix("_path"), load)
    return teacher.to(next(student.parameters()).device).eval()


def training_teacher(
    student: nn.Module,
    path: str | Path | None,
    policy_class: type[PreTrainedPolicy],
    config: PreTrainedConfig,
    flag: str = "teacher_path",
) -> PreTrainedPolicy:
    """The frozen `policy_class` teacher at `path` (`load_teacher`), kept as `kept_teacher` keeps it."""
    return kept_teacher(
        student, path, config, flag, policy_class.name, lambda: load_teacher(path, policy_class, config)
    )


def load_start_weights(model: nn.Module, state: dict[str, Tensor], own: tuple[str, ...], role: str) -> None:
    """Copy a trained checkpoint's `state` into `model` in place (its optimizer keeps its parameters); every key of
    `model` outside the prefixes `own` (what the model adds to the checkpoint's network) must be in `state`, and
    nothing else. Raises a ValueError naming the `role` ("student", "generator") where they differ."""
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as e:
        raise ValueError(f"The flow_unet checkpoint's network differs from the {role}'s (down_dims, ...): {e}") from e
    if unexpected or any(not key.startswith(own) for key in missing):
        raise ValueError(
            f"Cannot start the {role} from its flow_unet checkpoint: missing {missing}, unexpected {unexpected}"
        )
