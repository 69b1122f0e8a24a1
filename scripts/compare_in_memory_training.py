"""Check that the study trainer (lerobot-train fed from memory) trains exactly like lerobot-train.

    python scripts/compare_in_memory_training.py [--steps 300] [--policy-type diffusion]

Runs both for the same steps and seed on the keypoint config, reads the loss that each logs every
10 steps, and writes report/results/in_memory_check.json and report/figures/in_memory_check.png.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]


def run(trainer: list[str], steps: int, policy_type: str, out: Path) -> dict:
    args = [
        *trainer,
        f"--config_path={REPO / 'configs/pusht_keypoints_cpu.json'}",
        f"--policy.type={policy_type}",
        f"--steps={steps}",
        "--log_freq=10",
        f"--save_freq={steps}",
        "--seed=1000",
        f"--output_dir={out}",
    ]
    start = time.perf_counter()
    proc = subprocess.run(
        args,
        capture_output=True,
        text=True,
        check=True,
        env={"HF_HUB_OFFLINE": "1", "PATH": str(Path(sys.executable).parent)},
    )
    wall = time.perf_counter() - start
    rows = parse_train_log(proc.stdout + proc.stderr)
    return {
        "command": " ".join(args),
        "wall_s": wall,
        **{key: [r[key] for r in rows] for key in ("step", "loss", "update_s", "data_s")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--policy-type", default="diffusion")
    parser.add_argument("--work", type=Path, default=REPO / "outputs/in_memory_check")
    args = parser.parse_args()
    bin_dir = Path(sys.executable).parent
    results = {
        "lerobot-train": run(
            [str(bin_dir / "lerobot-train")], args.steps, args.policy_type, args.work / "lerobot_train"
        ),
        "in-memory": run(
            [sys.executable, "-m", "lerobot_flowpolicies.study.train"],
            args.steps,
            args.policy_type,
            args.work / "in_memory",
        ),
    }
    a, b = results["lerobot-train"]["loss"], results["in-memory"]["loss"]
    results["max_abs_loss_difference"] = max(abs(x - y) for x, y in zip(a, b, strict=True))
    for name in ("lerobot-train", "in-memory"):
        r = results[name]
        r["mean_step_s"] = sum(u + d for u, d in zip(r["update_s"], r["data_s"], strict=True)) / len(r["update_s"])
    (REPO / "report/results").mkdir(parents=True, exist_ok=True)
    (REPO / "report/results/in_memory_check.json").write_text(json.dumps(results, indent=1))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, style in (("lerobot-train", "-"), ("in-memory", "--")):
        r = results[name]
        ax.plot(r["step"], r["loss"], style, label=f"{name}: {r['mean_step_s']:.3f} s/step")
    ax.set(
        xlabel="step",
        ylabel="training loss (mean of 10 steps)",
        yscale="log",
        title=f"{args.policy_type}, batch 64, seed 1000: max |diff| {results['max_abs_loss_difference']:.2g}",
    )
    ax.legend()
    fig.tight_layout()
    fig.savefig(REPO / "report/figures/in_memory_check.png", dpi=110)
    print(
        json.dumps(
            {k: v for k, v in results.items() if not isinstance(v, dict)}
            | {
                n: {"wall_s": results[n]["wall_s"], "mean_step_s": results[n]["mean_step_s"]}
                for n in ("lerobot-train", "in-memory")
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
