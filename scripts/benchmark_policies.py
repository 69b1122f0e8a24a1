"""Training speed and per-chunk inference latency of every policy setting, in one run, on this machine.

    python scripts/benchmark_policies.py [--threads 2] [--train-steps 30] [--calls 100]
        [--settings SETTING ...] [--output report/results/benchmark_cpu]

All settings use the CPU keypoint config (configs/pusht_keypoints_cpu.json: UNet (64, 128, 256), batch 64)
on the local Push-T keypoint dataset, measured as `lerobot_flowpolicies.study.benchmark` says (the reflow
pairs table is random; latency is the median of `--calls` calls, and a setting that restarts after a stall also
gets that of a chunk drawn right after one). `--settings` measures some settings only (a
training seed's repeat is never measured: its network and sampler are its run's); compare rows of one output
only, since hosts differ between runs.
Writes <output>.json and <output>.md (default report/results/benchmark_cpu.{json,md}).
"""

import argparse
import json
import tempfile
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.common.reflow_pairs import save_reflow_pairs
from lerobot_flowpolicies.study.benchmark import benchmark_setting, policy_config
from lerobot_flowpolicies.study.machine import describe_machine
from lerobot_flowpolicies.study.settings import REPEATS, SETTINGS

REPO = Path(__file__).resolve().parents[1]
CONFIG = json.loads((REPO / "configs/pusht_keypoints_cpu.json").read_text())
DEFAULT_OUTPUT = REPO / "report/results/benchmark_cpu"


def stalled_cell(row: dict) -> str:
    """The markdown cell of a row's latency of a chunk drawn right after a stall (empty where not measured)."""
    latency = row.get("stalled_chunk_latency_ms_median")
    return " |" if latency is None else f" {latency:.1f} ms |"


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

    probe = policy_config(CONFIG, "flow_unet", {})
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
        rows.append(benchmark_setting(setting, CONFIG, dataset.meta, windows, pairs, args.train_steps, args.calls))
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
    stalled = any("stalled_chunk_latency_ms_median" in r for r in rows)
    lines = [
        f"Machine: {machine}; command: `{out['command']}`",
        "",
        "| setting | NFE / chunk | train step (batch 64) | train steps/s | chunk latency, batch 1 (median) | p90 |"
        + (" chunk after a stall (median) |" if stalled else ""),
        "|---|---:|---:|---:|---:|---:|" + ("---:|" if stalled else ""),
    ]
    lines += [
        f"| {r['setting']} | {r['nfe_per_chunk']} | {1000 * r['train_step_s']:.0f} ms | {r['train_steps_per_s']:.1f} | "
        f"{r['chunk_latency_ms_median']:.1f} ms | {r['chunk_latency_ms_p90']:.1f} ms |"
        + (stalled_cell(r) if stalled else "")
        for r in rows
    ]
    args.output.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
