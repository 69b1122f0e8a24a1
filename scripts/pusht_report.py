"""Build the Push-T study's table and learning-curve figure from report/results/pusht/.

    python scripts/pusht_report.py

Writes report/results/pusht_table.md and report/results/pusht_paired.md (and the same tables into
report/report.md, between its pusht_table and pusht_paired markers) and report/figures/pusht_learning_curves.png
from whatever results exist. Success rate with the 68% interval of its Beta(k + 1, n - k + 1) posterior;
average max reward is the Diffusion Policy paper's Push-T score (max over the episode of
min(1, coverage / 0.95)); NFE from the setting, latency from report/results/benchmark_cpu.json. The paired
table compares each setting's final checkpoint with DDPM-100 episode by episode on the env seeds both ran: the
episodes only one of the two succeeds on, and the two-sided exact sign test on them.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from scipy.stats import beta, binomtest

from lerobot_flowpolicies.study.settings import SETTINGS, nfe

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "report/results/pusht"
REFERENCE = "diffusion_ddpm100"  # what the paired table compares every setting with


def success_interval(successes: list[bool]) -> tuple[float, float, float]:
    k, n = sum(successes), len(successes)
    posterior = beta(k + 1, n - k + 1)
    return 100 * k / n, 100 * posterior.ppf(0.16), 100 * posterior.ppf(0.84)


def paired_row(setting: str, result: dict, reference: dict) -> str:
    """One row of the paired table: `result` against `reference` on the env seeds both ran."""
    n = min(result["n_episodes"], reference["n_episodes"])
    pairs = list(zip(result["successes"][:n], reference["successes"][:n], strict=True))
    only, only_ref = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
    p = binomtest(only, only + only_ref).pvalue if only + only_ref else 1.0
    both = sum(a and b for a, b in pairs)
    p_text = "<0.001" if p < 0.001 else f"{p:.3f}"
    return f"| {setting} | {result['step']} | {n} | {both} | {only} | {only_ref} | {p_text} |"


def write_block(report: Path, name: str, table: str) -> None:
    """Replace what stands between report.md's `<!-- name -->` and `<!-- /name -->` markers by `table`."""
    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    head, rest = report.read_text().split(start, 1)
    report.write_text(head + start + "\n" + table + end + rest.split(end, 1)[1])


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
    paired = [
        f"| setting | step | shared env seeds | both succeed | only this one | only {REFERENCE} | sign test p |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    finals = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for setting in settings:
        runs = [json.loads(p.read_text()) for p in sorted((RESULTS / setting).glob("step_*.json"))]
        train_path = RESULTS / f"train_{runs[0]['training_run']}.json"
        train = json.loads(train_path.read_text()) if train_path.exists() else None
        bench_row = latency.get(setting)
        chunk_ms = f"{bench_row['chunk_latency_ms_median']:.1f} ms" if bench_row else ""
        for r in runs:
            rate, lo, hi = success_interval(r["successes"])
            final = train is not None and r["step"] == max(s["to_step"] for s in train["segments"])
            wall = f"{train['wall_s'] / 60:.0f} min" if final else ""
            speed = f"{train['logged_steps_per_s']:.2f}" if final else ""
            lines.append(
                f"| {setting} | {r['step']} | {r['n_episodes']} | {rate:.0f} ({lo:.0f}-{hi:.0f}) "
                f"| {r['avg_max_reward']:.3f} | {nfe(setting)} | {chunk_ms} | {wall} | {speed} |"
            )
        finals[setting] = runs[-1]
        steps = [r["step"] for r in runs]
        axes[0].plot(steps, [r["avg_max_reward"] for r in runs], marker="o", label=setting)
        axes[1].plot(steps, [100 * sum(r["successes"]) / len(r["successes"]) for r in runs], marker="o", label=setting)
    axes[0].set(xlabel="training step", ylabel="average max reward", title="Push-T keypoints: learning curves")
    axes[1].set(xlabel="training step", ylabel="success rate (%)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(REPO / "report/figures/pusht_learning_curves.png", dpi=110)
    if REFERENCE in finals:
        paired += [paired_row(s, r, finals[REFERENCE]) for s, r in finals.items() if s != REFERENCE]
    for name, rows in (("pusht_table", lines), ("pusht_paired", paired)):
        table = "\n".join(rows) + "\n"
        (REPO / f"report/results/{name}.md").write_text(table)
        write_block(REPO / "report/report.md", name, table)
        print(table)


if __name__ == "__main__":
    main()
