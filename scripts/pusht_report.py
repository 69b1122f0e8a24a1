"""Build the Push-T study's table and learning-curve figure from report/results/pusht/.

    python scripts/pusht_report.py

Writes report/results/pusht_table.md (and the same table into report/report.md, between its pusht_table
markers) and report/figures/pusht_learning_curves.png from whatever results exist (the study can span
sessions). Success rate with the 68% interval of its Beta(k + 1, n - k + 1) posterior; average max reward
is the Diffusion Policy paper's Push-T score (max over the episode of min(1, coverage / 0.95)); latency
and NFE from report/results/benchmark_cpu.json.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from scipy.stats import beta

from lerobot_flowpolicies.study.settings import SETTINGS

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "report/results/pusht"
TABLE_START, TABLE_END = "<!-- pusht_table -->", "<!-- /pusht_table -->"  # the table's place in report.md


def success_interval(successes: list[bool]) -> tuple[float, float, float]:
    k, n = sum(successes), len(successes)
    posterior = beta(k + 1, n - k + 1)
    return 100 * k / n, 100 * posterior.ppf(0.16), 100 * posterior.ppf(0.84)


def main() -> None:
    bench = (
        json.loads((REPO / "report/results/benchmark_cpu.json").read_text())
        if (REPO / "report/results/benchmark_cpu.json").exists()
        else {"rows": []}
    )
    latency = {r["setting"]: r for r in bench["rows"]}
    settings = [s for s in SETTINGS if (RESULTS / s).is_dir()]  # in the protocol's order
    lines = [
        "| setting | step | episodes | success % (68% interval) | avg max reward | NFE / chunk "
        "| chunk latency (batch 1) | train wall | train steps/s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for setting in settings:
        runs = [json.loads(p.read_text()) for p in sorted((RESULTS / setting).glob("step_*.json"))]
        train_path = RESULTS / f"train_{runs[0]['training_run']}.json"
        train = json.loads(train_path.read_text()) if train_path.exists() else None
        bench_row = latency.get(setting)
        nfe = bench_row["nfe_per_chunk"] if bench_row else ""
        chunk_ms = f"{bench_row['chunk_latency_ms_median']:.1f} ms" if bench_row else ""
        for r in runs:
            rate, lo, hi = success_interval(r["successes"])
            final = train is not None and r["step"] == max(s["to_step"] for s in train["segments"])
            wall = f"{train['wall_s'] / 60:.0f} min" if final else ""
            speed = f"{train['logged_steps_per_s']:.2f}" if final else ""
            lines.append(
                f"| {setting} | {r['step']} | {r['n_episodes']} | {rate:.0f} ({lo:.0f}-{hi:.0f}) "
                f"| {r['avg_max_reward']:.3f} | {nfe} | {chunk_ms} | {wall} | {speed} |"
            )
        steps = [r["step"] for r in runs]
        axes[0].plot(steps, [r["avg_max_reward"] for r in runs], marker="o", label=setting)
        axes[1].plot(steps, [100 * sum(r["successes"]) / len(r["successes"]) for r in runs], marker="o", label=setting)
    axes[0].set(xlabel="training step", ylabel="average max reward", title="Push-T keypoints: learning curves")
    axes[1].set(xlabel="training step", ylabel="success rate (%)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(REPO / "report/figures/pusht_learning_curves.png", dpi=110)
    table = "\n".join(lines) + "\n"
    (REPO / "report/results/pusht_table.md").write_text(table)
    report = REPO / "report/report.md"
    head, rest = report.read_text().split(TABLE_START, 1)
    report.write_text(head + TABLE_START + "\n" + table + TABLE_END + rest.split(TABLE_END, 1)[1])
    print("\n".join(lines))


if __name__ == "__main__":
    main()
