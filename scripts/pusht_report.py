"""Build the Push-T study's tables, learning-curve and NFE figures from report/results/pusht/.

    python scripts/pusht_report.py

Writes report/results/pusht_table.md, pusht_paired.md, pusht_500.md and pusht_seeds.md (and the same tables
into report/report.md, between its markers of the same names), report/figures/
pusht_learning_curves.png and pusht_nfe.png from whatever results exist. Success rate with the 68% interval
of its Beta(k + 1, n - k + 1) posterior; average max reward is the Diffusion Policy paper's Push-T score
(max over the episode of min(1, coverage / 0.95)); NFE from the setting, latency from
report/results/benchmark_cpu.json. The paired table compares each setting's final checkpoint with DDPM-100
episode by episode on the env seeds both ran: the episodes only one of the two succeeds on, and the two-sided
exact sign test on them. The 500-episode table does the same for the settings re-evaluated on 500 episodes.
A run warm-started from its reflow teacher counts the teacher's training up to that checkpoint in its train
wall time. The seed table gives each repeated setting (`settings.SEEDED`) for each training seed.
"""

import json
import statistics
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from scipy.stats import beta, binomtest

from lerobot_flowpolicies.study.settings import (
    EXTRA_SEEDS,
    LARGE_EVAL_PREFIX,
    SEEDED,
    SETTINGS,
    TRAINING_SEED,
    nfe,
    seeded_setting,
)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "report/results/pusht"
REFERENCE = "diffusion_ddpm100"  # what the paired table compares every setting with
# the learning-curve figure's settings: each training run at its default sampler
LEARNING_CURVES = (
    "diffusion_ddpm100",
    "diffusion_ddim10",
    "regression_unet",
    "flow_unet_k1",
    "flow_unet_k10",
    "flow_unet_reflow_k1",
    "flow_unet_reflow_warm_k1",
    "meanflow_unet_k1",
    "meanflow_unet_equal_wall_k1",
    "shortcut_unet_k1",
)
# success and average max reward against NFE: each family's settings, by NFE
NFE_CURVES = {
    "flow_unet (Euler K)": ["flow_unet_k1", "flow_unet_k2", "flow_unet_k4", "flow_unet_k10"],
    "diffusion (DDIM K, DDPM 100)": [
        "diffusion_ddim1",
        "diffusion_ddim2",
        "diffusion_ddim4",
        "diffusion_ddim10",
        "diffusion_ddpm100",
    ],
    "flow_unet_reflow_warm (1 step)": ["flow_unet_reflow_warm_k1"],
    "meanflow_unet (1 step)": ["meanflow_unet_k1"],
    "shortcut_unet (K steps)": ["shortcut_unet_k1", "shortcut_unet_k2", "shortcut_unet_k4"],
}


def success_interval(successes: list[bool]) -> tuple[float, float, float]:
    k, n = sum(successes), len(successes)
    posterior = beta(k + 1, n - k + 1)
    return 100 * k / n, 100 * posterior.ppf(0.16), 100 * posterior.ppf(0.84)


def paired_cells(result: dict, reference: dict) -> str:
    """Shared env seeds, both succeed, only `result`, only `reference`, sign test p: as table cells."""
    n = min(result["n_episodes"], reference["n_episodes"])
    pairs = list(zip(result["successes"][:n], reference["successes"][:n], strict=True))
    only, only_ref = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
    p = binomtest(only, only + only_ref).pvalue if only + only_ref else 1.0
    both = sum(a and b for a, b in pairs)
    p_text = "<0.001" if p < 0.001 else f"{p:.3f}"
    return f"{n} | {both} | {only} | {only_ref} | {p_text}"


def paired_row(setting: str, result: dict, reference: dict) -> str:
    """One row of the paired table: `result` against `reference` on the env seeds both ran."""
    return f"| {setting} | {result['step']} | {paired_cells(result, reference)} |"


def inherited(training_run: str) -> dict:
    """The teacher's steps and wall time a warm-started run inherits (train_<run>.json's warm_start), or zeros."""
    path = RESULTS / f"train_{training_run}.json"
    warm = json.loads(path.read_text()).get("warm_start", {}) if path.exists() else {}
    return {"steps": warm.get("steps", 0), "wall_s": warm.get("wall_s", 0.0)}


def large_eval_table(results: dict[str, dict]) -> list[str]:
    """The 500-episode table: each setting's success, average max reward and paired comparison with DDPM-100;
    train steps count a warm-started run's teacher steps."""
    rows = [
        f"| setting | NFE / chunk | train steps | success % (68% interval) | avg max reward | shared env seeds "
        f"| both succeed | only this one | only {REFERENCE} | sign test p |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for setting, r in results.items():
        rate, lo, hi = success_interval(r["successes"])
        paired = paired_cells(r, results[REFERENCE]) if REFERENCE in results and setting != REFERENCE else "| | | |"
        rows.append(
            f"| {setting} | {nfe(setting)} | {r['step'] + inherited(r['training_run'])['steps']} "
            f"| {rate:.1f} ({lo:.1f}-{hi:.1f}) "
            f"| {r['avg_max_reward']:.3f} | {paired} |"
        )
    return rows


def seed_table(finals: dict[str, dict]) -> list[str]:
    """Each repeated setting's final 100-episode success and average max reward for each training seed (a seed
    whose run has not reached its final evaluation is left empty), and the mean and standard deviation of the
    success rate over the seeds that ran."""
    seeds = (TRAINING_SEED, *EXTRA_SEEDS)
    rows = [
        "| setting | "
        + " | ".join(f"seed {seed}: success %, avg max reward" for seed in seeds)
        + " | seeds | success % over seeds (mean ± sd) |",
        "|---|" + "---:|" * (len(seeds) + 2),
    ]
    for setting in [s for names in SEEDED.values() for s in names]:
        names = [setting if seed == TRAINING_SEED else seeded_setting(setting, seed) for seed in seeds]
        results = [finals[name] if finals.get(name, {}).get("n_episodes") == 100 else None for name in names]
        rates = [None if r is None else 100 * sum(r["successes"]) / r["n_episodes"] for r in results]
        cells = [
            "" if r is None else f"{rate:.0f}, {r['avg_max_reward']:.3f}"
            for rate, r in zip(rates, results, strict=True)
        ]
        ran = [rate for rate in rates if rate is not None]
        spread = f"{statistics.mean(ran):.1f} ± {statistics.stdev(ran):.1f}" if len(ran) > 1 else ""
        rows.append(f"| {setting} | {' | '.join(cells)} | {len(ran)} | {spread} |")
    return rows


def plot_nfe(finals: dict[str, dict], path: Path) -> None:
    """Success (with its 68% interval) and average max reward of the final checkpoints against NFE; each
    family's points are shifted by a few percent in NFE so that the one-step points stay apart."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, ((label, curve), marker) in enumerate(zip(NFE_CURVES.items(), "osD^v", strict=True)):
        points = [(nfe(s), finals[s]) for s in curve if s in finals]
        if not points:
            continue
        x = [k * 1.06 ** (i - 2) for k, _ in points]
        rates = [success_interval(r["successes"]) for _, r in points]
        (line,) = axes[0].plot(x, [rate for rate, _, _ in rates], marker=marker, label=label)
        # the interval, drawn as is: at 0 of n successes the rate k / n lies below it
        axes[0].vlines(x, [lo for _, lo, _ in rates], [hi for _, _, hi in rates], color=line.get_color())
        axes[1].plot(x, [r["avg_max_reward"] for _, r in points], marker=marker, label=label)
    episodes = sorted({finals[s]["n_episodes"] for curve in NFE_CURVES.values() for s in curve if s in finals})
    title = f"Push-T keypoints, final checkpoints, {'/'.join(map(str, episodes))} episodes"
    axes[0].set(xscale="log", xlabel="network calls per action chunk (NFE)", ylabel="success rate (%)", title=title)
    axes[1].set(xscale="log", xlabel="network calls per action chunk (NFE)", ylabel="average max reward")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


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
        warm = inherited(runs[0]["training_run"])
        bench_row = latency.get(setting)
        chunk_ms = f"{bench_row['chunk_latency_ms_median']:.1f} ms" if bench_row else ""
        for r in runs:
            rate, lo, hi = success_interval(r["successes"])
            final = train is not None and r["step"] == max(s["to_step"] for s in train["segments"])
            wall = f"{(train['wall_s'] + warm['wall_s']) / 60:.0f} min" if final else ""
            speed = f"{train['logged_steps_per_s']:.2f}" if final else ""
            lines.append(
                f"| {setting} | {r['step']} | {r['n_episodes']} | {rate:.0f} ({lo:.0f}-{hi:.0f}) "
                f"| {r['avg_max_reward']:.3f} | {nfe(setting)} | {chunk_ms} | {wall} | {speed} |"
            )
        finals[setting] = runs[-1]
        if setting in LEARNING_CURVES:
            steps = [r["step"] + warm["steps"] for r in runs]
            axes[0].plot(steps, [r["avg_max_reward"] for r in runs], marker="o", label=setting)
            axes[1].plot(steps, [100 * sum(r["successes"]) / len(r["successes"]) for r in runs], marker="o")
    axes[0].set(xlabel="training step (with a warm start's teacher steps)", ylabel="average max reward")
    axes[1].set(xlabel="training step (with a warm start's teacher steps)", ylabel="success rate (%)")
    fig.suptitle("Push-T keypoints: learning curves (50, 50 and 100 episodes)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(REPO / "report/figures/pusht_learning_curves.png", dpi=110)
    if REFERENCE in finals:
        paired += [paired_row(s, r, finals[REFERENCE]) for s, r in finals.items() if s != REFERENCE]
    plot_nfe(finals, REPO / "report/figures/pusht_nfe.png")
    large = {
        s: json.loads(p.read_text())
        for s in settings
        for p in sorted((RESULTS / s).glob(f"{LARGE_EVAL_PREFIX}step_*.json"))[-1:]
    }
    tables = {
        "pusht_table": lines,
        "pusht_paired": paired,
        "pusht_500": large_eval_table(large),
        "pusht_seeds": seed_table(finals),
    }
    for name, rows in tables.items():
        table = "\n".join(rows) + "\n"
        (REPO / f"report/results/{name}.md").write_text(table)
        write_block(REPO / "report/report.md", name, table)
        print(table)


if __name__ == "__main__":
    main()
