"""Training speed and per-chunk inference latency of every policy setting, in one run, on this machine.

    python scripts/benchmark_policies.py [--threads 2] [--train-steps 30] [--calls 100]
        [--settings SETTING ...] [--output report/results/benchmark_cpu]

All settings use the CPU keypoint config (configs/pusht_keypoints_cpu.json: UNet (64, 128, 256), batch 64)
on the local Push-T keypoint dataset. Speed does not depend on the weights, so policies are built fresh
(the reflow pairs table is random). Train step: preprocessor + forward + backward + Adam on a batch
of real windows (data loading excluded). Latency: `predict_action_chunk` at batch 1, median of `--calls`
calls. NFE: UNet calls per chunk, counted by a forward hook on the UNet (so LeRobot's diffusion is counted
the same way). `--settings` measures some settings only (a training seed's repeat is never measured: its
network and sampler are its run's); compare rows of one output only, since hosts differ between runs.
Writes <output>.json and <output>.md (default report/results/benchmark_cpu.{json,md}).
"""

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from torch.utils.data import default_collate

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.common.nfe import UnetCallCounter
from lerobot_flowpolicies.common.reflow_pairs import save_reflow_pairs
from lerobot_flowpolicies.study.machine import describe_machine
from lerobot_flowpolicies.study.settings import REPEATS, SETTINGS, TRAININGS

REPO = Path(__file__).resolve().parents[1]
CONFIG = json.loads((REPO / "configs/pusht_keypoints_cpu.json").read_text())
DEFAULT_OUTPUT = REPO / "report/results/benchmark_cpu"


def policy_config(policy_type: str, overrides: dict) -> PreTrainedConfig:
    fields = {k: v for k, v in CONFIG["policy"].items() if k != "type"}
    fields["down_dims"] = tuple(fields["down_dims"])
    return PreTrainedConfig.get_choice_class(policy_type)(**(fields | overrides))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--train-steps", type=int, default=30)
    parser.add_argument("--calls", type=int, default=100)
    measured = [setting for setting, (run, _) in SETTINGS.items() if run not in REPEATS]
    parser.add_argument("--settings", nargs="+", default=measured, choices=measured, metavar="SETTING")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    probe = policy_config("flow_unet", {})
    fps = 10
    delta = {
        k: [i / fps for i in probe.observation_delta_indices]
        for k in ("observation.state", "observation.environment_state")
    }
    dataset = LeRobotDataset(
        CONFIG["dataset"]["repo_id"],
        delta_timestamps=delta | {"action": [i / fps for i in probe.action_delta_indices]},
    )
    windows = [dataset[i] for i in torch.randperm(len(dataset))[: 64 * 4].tolist()]
    shape = (dataset.num_frames, 4, probe.horizon, dataset.meta.features["action"]["shape"][0])
    pairs = save_reflow_pairs(
        torch.randn(shape),
        torch.randn(shape),
        {"horizon": probe.horizon, "n_obs_steps": probe.n_obs_steps},
        Path(tempfile.mkdtemp()) / "pairs.safetensors",
    )

    rows = []
    for setting in args.settings:
        run, eval_overrides = SETTINGS[setting]
        policy_type, train_overrides = TRAININGS[run]
        overrides = {k: (str(pairs) if v == "{pairs}" else v) for k, v in (train_overrides | eval_overrides).items()}
        cfg = policy_config(policy_type, overrides)
        policy = make_policy(cfg, ds_meta=dataset.meta)
        pre, _ = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
        calls = UnetCallCounter(policy.diffusion.unet)

        optimizer = cfg.get_optimizer_preset().build(policy.parameters())
        policy.train()
        step_times = []
        for step in range(args.train_steps + 3):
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
            for i in range(args.calls + 5):
                calls.reset()
                start = time.perf_counter()
                policy.predict_action_chunk(obs)
                if i >= 5:
                    latencies.append(time.perf_counter() - start)
        rows.append(
            {
                "setting": setting,
                "policy_type": policy_type,
                "nfe_per_chunk": calls.calls,
                "train_step_s": statistics.median(step_times),
                "train_steps_per_s": 1 / statistics.median(step_times),
                "chunk_latency_ms_median": 1000 * statistics.median(latencies),
                "chunk_latency_ms_p90": 1000 * statistics.quantiles(latencies, n=10)[-1],
            }
        )
        print(rows[-1], flush=True)

    machine = describe_machine(torch_threads=args.threads)
    command = f"python scripts/benchmark_policies.py --threads {args.threads} --train-steps {args.train_steps} "
    command += f"--calls {args.calls}"
    if args.settings != measured:
        command += f" --settings {' '.join(args.settings)}"
    if args.output != DEFAULT_OUTPUT:
        command += f" --output {args.output}"
    out = {"machine": machine, "torch": torch.__version__, "command": command, "rows": rows}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.with_suffix(".json").write_text(json.dumps(out, indent=1))
    lines = [
        f"Machine: {machine}; command: `{out['command']}`",
        "",
        "| setting | NFE / chunk | train step (batch 64) | train steps/s | chunk latency, batch 1 (median) | p90 |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['setting']} | {r['nfe_per_chunk']} | {1000 * r['train_step_s']:.0f} ms | {r['train_steps_per_s']:.1f} | "
        f"{r['chunk_latency_ms_median']:.1f} ms | {r['chunk_latency_ms_p90']:.1f} ms |"
        for r in rows
    ]
    args.output.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
