"""Build the Push-T study's tables, learning-curve and NFE figures from report/results/pusht/.

    python scripts/pusht_report.py

Writes report/results/pusht_table.md, pusht_paired.md, pusht_500.md, pusht_held_out.md (the settings chosen
on the 100-episode screen, on the 400 env seeds of the 500 it did not use; pusht_held_out_summary.md, the
report's rows of it), pusht_seeds.md, pusht_gifs.md (the
rollout GIFs, each with its episode's outcome and max reward), pusht_gifs_summary.md (four of them) and
pusht_far_off_overlap.md (the env seeds far off with both of two settings, `tables.FAR_OFF_OVERLAP`), and
the same tables into report/report.md and report/details.md wherever their markers of the same names stand,
report/figures/pusht_learning_curves.png and pusht_nfe.png from whatever results exist. Success rate with the
68% interval of its Beta(k + 1, n - k + 1) posterior; average max reward is the Diffusion Policy paper's Push-T score
(max over the episode of min(1, coverage / 0.95)); NFE from the setting, latency from
report/results/benchmark_cpu.json. The paired table compares each setting's final checkpoint with DDPM-100
episode by episode on the env seeds both ran: the episodes only one of the two succeeds on, and the two-sided
exact sign test on them. The 500-episode table does the same for the settings re-evaluated on 500 episodes.
A run warm-started from its reflow teacher counts the teacher's training up to that checkpoint in its train
wall time. The seed tables give each repeated setting (`settings.SEEDED`) for each training seed, on the 100-episode
protocol and on the held-out env seeds of the 500 episodes.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from lerobot_flowpolicies.study.settings import (
    LARGE_EVAL_EPISODES,
    LARGE_EVAL_PREFIX,
    REFERENCE,
    SETTINGS,
    nfe,
    read_benchmark,
)
from lerobot_flowpolicies.study.tables import (
    DETAILS_ONLY_HELD_OUT,
    FAR_OFF,
    LEARNING_CURVES,
    NEAR_MISS,
    SCREEN_EPISODES,
    SUMMARY_GIFS,
    failures_table,
    far_off_overlap_table,
    gif_row,
    held_out,
    held_out_table,
    inherited,
    large_eval_table,
    outcome_cells,
    paired_row,
    plot_nfe,
    seed_table,
    success_interval,
    write_block,
)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "report/results/pusht"
DOCS = (REPO / "report/report.md", REPO / "report/details.md")  # each table goes where its markers stand


def main() -> None:
    bench = read_benchmark(REPO)
    latency = {r["setting"]: r for r in bench["rows"]}
    settings = [s for s in SETTINGS if (RESULTS / s).is_dir()]  # in the protocol's order
    lines = [
        "| setting | step | episodes | success % (68% interval) | avg max reward "
        f"| failed, max reward >= {NEAR_MISS} | failed, < {FAR_OFF} | NFE / chunk "
        "| chunk latency (batch 1) | train wall | train steps/s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    paired = [
        f"| setting | step | shared env seeds | both succeed | only this one | only {REFERENCE} | sign test p |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    finals = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax in axes:  # one colour per learning curve: they outnumber the default cycle's 10
        ax.set_prop_cycle(color=plt.get_cmap("tab20").colors)
    for setting in settings:
        runs = [json.loads(p.read_text()) for p in sorted((RESULTS / setting).glob("step_*.json"))]
        train_path = RESULTS / f"train_{runs[0]['training_run']}.json"
        train = json.loads(train_path.read_text()) if train_path.exists() else None
        warm = inherited(RESULTS, runs[0]["training_run"])
        bench_row = latency.get(setting)
        chunk_ms = f"{bench_row['chunk_latency_ms_median']:.1f} ms" if bench_row else ""
        for r in runs:
            rate, lo, hi = success_interval(r["successes"])
            final = train is not None and r["step"] == max(s["to_step"] for s in train["segments"])
            wall = f"{(train['wall_s'] + warm['wall_s']) / 60:.0f} min" if final else ""
            speed = f"{train['logged_steps_per_s']:.2f}" if final else ""
            lines.append(
                f"| {setting} | {r['step']} | {r['n_episodes']} | {rate:.0f} ({lo:.0f}-{hi:.0f}) "
                f"| {r['avg_max_reward']:.3f} | {outcome_cells(r)} | {nfe(setting)} | {chunk_ms} | {wall} | {speed} |"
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
    gallery = ["| setting | first rollout | second rollout |", "|---|---|---|"]
    tables = {
        "pusht_table": lines,
        "pusht_paired": paired,
        "pusht_500": large_eval_table(large, RESULTS),
        "pusht_held_out": held_out_table(large),
        "pusht_held_out_summary": held_out_table(large, hidden=DETAILS_ONLY_HELD_OUT),
        "pusht_seeds": seed_table(finals),
        "pusht_seeds_held_out": seed_table(
            {s: held_out(r) for s, r in large.items()}, n_episodes=LARGE_EVAL_EPISODES - SCREEN_EPISODES
        ),
        "pusht_far_off_overlap": far_off_overlap_table(large),
        "pusht_gifs": gallery + [gif_row(s, r) for s, r in finals.items() if r.get("gifs")],
        "pusht_gifs_summary": gallery + [gif_row(s, finals[s]) for s in SUMMARY_GIFS if s in finals],
    }
    failures = REPO / "report/results/pusht_failures.json"
    if failures.exists():
        tables["pusht_failures"] = failures_table(json.loads(failures.read_text()))
    for name, rows in tables.items():
        table = "\n".join(rows) + "\n"
        (REPO / f"report/results/{name}.md").write_text(table)
        for doc in DOCS:
            if f"<!-- {name} -->" in doc.read_text():
                write_block(doc, name, table)
        print(table)


if __name__ == "__main__":
    main()
