"""Evaluating a checkpoint: `lerobot-eval` on gym-pusht (the command and its result, as the study, the image
study and the tests run it), and the policy with evaluation-time overrides applied the way lerobot-eval does."""

import dataclasses
import json
from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types that trained_policy_fields reads)


def lerobot_eval_command(
    executable: str | Path,
    checkpoint: str | Path,
    output_dir: str | Path,
    n_episodes: int,
    *,
    flags: tuple[str, ...] | list[str] = (),
    obs_type: str = "environment_state_agent_pos",
    seed: int | None = None,
    episode_length: int | None = None,
    batch_size: int | None = None,
) -> list[str]:
    """`lerobot-eval` of `checkpoint` on Push-T with synchronous envs (LeRobot's async envs crash here), episodes
    from env seed `seed` on, in batches of `batch_size` (default: all at once); `flags` are further lerobot-eval
    flags, e.g. the policy's evaluation-time overrides (`--policy.num_inference_steps=1`)."""
    return [
        str(executable),
        f"--policy.path={checkpoint}",
        *flags,
        "--env.type=pusht",
        f"--env.obs_type={obs_type}",
        *([f"--env.episode_length={episode_length}"] if episode_length is not None else []),
        f"--eval.n_episodes={n_episodes}",
        f"--eval.batch_size={batch_size or n_episodes}",
        "--eval.use_async_envs=false",
        *([f"--seed={seed}"] if seed is not None else []),
        f"--output_dir={output_dir}",
    ]


def read_eval_result(output_dir: str | Path) -> dict:
    """What `lerobot-eval` wrote to `output_dir`/eval_info.json: the overall `pc_success`, `avg_max_reward` and
    `n_episodes`, and per episode `successes`, `max_rewards`, `sum_rewards` and `video_paths` (rendered ones)."""
    info = json.loads((Path(output_dir) / "eval_info.json").read_text())
    metrics = info["per_task"][0]["metrics"]
    episodes = {key: metrics.get(key, []) for key in ("successes", "max_rewards", "sum_rewards", "video_paths")}
    overall = {key: info["overall"][key] for key in ("pc_success", "avg_max_reward", "n_episodes")}
    return overall | episodes


def trained_policy_fields(checkpoint: str | Path) -> dict:
    """The policy config fields `checkpoint` was trained with (its train_config.json), with each field its type
    gained since at that field's default."""
    policy = json.loads((Path(checkpoint) / "train_config.json").read_text())["policy"]
    fields = dataclasses.fields(PreTrainedConfig.get_choice_class(policy["type"]))
    return {f.name: f.default for f in fields if f.default is not dataclasses.MISSING} | policy


def load_policy(checkpoint: str | Path, overrides: dict | None = None, device: str | None = None) -> tuple:
    """(policy in eval mode, preprocessor, postprocessor) of `checkpoint`, with `overrides` ({"num_inference_steps":
    1}) parsed and validated as `lerobot-eval --policy.num_inference_steps=1` would; `device` if given."""
    flags = [f"--{key}={value}" for key, value in (overrides or {}).items()]
    config = PreTrainedConfig.from_pretrained(checkpoint, cli_overrides=flags)
    if device is not None:
        config.device = device
    policy = get_policy_class(config.type).from_pretrained(checkpoint, config=config).eval()
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(checkpoint))
    return policy, preprocessor, postprocessor
