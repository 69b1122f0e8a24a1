"""Training speed and per-chunk latency of one study setting, on this machine (`scripts/benchmark_policies.py`).

Speed does not depend on the weights, so policies are built fresh from the keypoint config. Train step:
preprocessor + forward + backward + Adam on a batch of real windows (data loading excluded), after 3 warm-up
steps. Latency: `predict_action_chunk` at batch 1, after 5 warm-up calls; for a setting that restarts after a stall
(`stall_distance` > 0), also the chunks `select_action` draws right after one (`stalled_chunk_latencies`). NFE: UNet
calls per chunk, counted by a forward hook on the UNet (so LeRobot's diffusion is counted the same way).
"""

import statistics
import time
from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors
from torch.utils.data import default_collate

from lerobot_flowpolicies.common.nfe import UnetCallCounter
from lerobot_flowpolicies.study.settings import SETTINGS, TRAININGS


def policy_config(config: dict, policy_type: str, overrides: dict) -> PreTrainedConfig:
    """`policy_type`'s config with the `policy` fields of a train config (configs/*.json) and `overrides`."""
    fields = {k: v for k, v in config["policy"].items() if k != "type"}
    fields["down_dims"] = tuple(fields["down_dims"])
    return PreTrainedConfig.get_choice_class(policy_type)(**(fields | overrides))


def stalled_chunk_latencies(policy, obs: dict[str, torch.Tensor], calls_n: int) -> list[float]:
    """Seconds of each of `calls_n` chunks that `select_action` draws right after a stall, after 5 warm-up chunks:
    one observation (B = 1) held, so that the robot never moves and every chunk after an episode's first restarts
    (with `stall_candidates` > 1, on that many rows)."""
    policy.reset()
    steps, latencies = policy.config.n_action_steps, []
    for i in range((calls_n + 6) * steps):
        start = time.perf_counter()
        policy.select_action(dict(obs))
        if i % steps == 0 and i >= 6 * steps:  # a call that drew a chunk, not the episode's first or a warm-up
            latencies.append(time.perf_counter() - start)
    return latencies


def benchmark_setting(
    setting: str,
    config: dict,
    meta: LeRobotDatasetMetadata,
    windows: list[dict],
    pairs: Path,
    train_steps: int,
    calls_n: int,
) -> dict:
    """Median train step (batches of 64 of `windows`), median and p90 chunk latency over `calls_n` calls, and NFE
    of `setting`, its policy built from `config` with `pairs` as its reflow pairs table where it trains on one (and
    fresh weights where it starts from another run's)."""
    run, eval_overrides = SETTINGS[setting]
    policy_type, train_overrides = TRAININGS[run]
    overrides = {k: (str(pairs) if v == "{pairs}" else v) for k, v in (train_overrides | eval_overrides).items()}
    overrides.pop("pretrained_path", None)  # a warm start's first weights: fresh ones time the same
    cfg = policy_config(config, policy_type, overrides)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    counter = UnetCallCounter(policy.diffusion.unet)

    optimizer = cfg.get_optimizer_preset().build(policy.parameters())
    policy.train()
    step_times = []
    for step in range(train_steps + 3):
        batch = pre(default_collate(windows[64 * (step % 4) : 64 * (step % 4 + 1)]))
        start = time.perf_counter()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step >= 3:
            step_times.append(time.perf_counter() - start)

    policy.eval()
    obs = pre(default_collate(windows[:1]))
    obs = {k: v for k, v in obs.items() if k.startswith("observation.") and not k.endswith("_is_pad")}
    latencies = []
    with torch.no_grad():
        for i in range(calls_n + 5):
            counter.reset()
            start = time.perf_counter()
            policy.predict_action_chunk(obs)
            if i >= 5:
                latencies.append(time.perf_counter() - start)
        nfe = counter.calls
        restarts = getattr(cfg, "stall_distance", 0) > 0
        stalled = stalled_chunk_latencies(policy, {k: v[:, -1] for k, v in obs.items()}, calls_n) if restarts else []
    row = {
        "setting": setting,
        "policy_type": policy_type,
        "nfe_per_chunk": nfe,
        "train_step_s": statistics.median(step_times),
        "train_steps_per_s": 1 / statistics.median(step_times),
        "chunk_latency_ms_median": 1000 * statistics.median(latencies),
        "chunk_latency_ms_p90": 1000 * statistics.quantiles(latencies, n=10)[-1],
    }
    if restarts:
        row["stalled_chunk_latency_ms_median"] = 1000 * statistics.median(stalled)
    return row
