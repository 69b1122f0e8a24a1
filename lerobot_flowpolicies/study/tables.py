"""The Push-T study's tables and NFE figure, from its result files: success with the 68% interval of its
Beta(k + 1, n - k + 1) posterior, and each setting paired with DDPM-100 episode by episode on the env seeds both
ran (the episodes only one of the two succeeds on, and the two-sided exact sign test on them)."""

import json
import statistics
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from scipy.stats import beta, binomtest, t

from lerobot_flowpolicies.study.settings import (
    EXTRA_SEEDS,
    REFERENCE,
    SEEDED,
    SEEDED_LARGE_EVAL,
    SETTINGS,
    TRAINING_SEEDS,
    builds_on,
    nfe,
    seeded_setting,
    training_seed,
)

# the learning-curve figure's settings: each training run at its default sampler
LEARNING_CURVES = (
    "diffusion_ddpm100",
    "diffusion_ddim10",
    "regression_unet",
    "flow_unet_k1",
    "flow_unet_k10",
    "flow_unet_ddpm_times_k1",
    "flow_unet_ddpm_times_k10",
    "flow_unet_reflow_k1",
    "flow_unet_reflow_ddpm_k1",
    "flow_unet_reflow_warm_k1",
    "meanflow_unet_k1",
    "meanflow_unet_equal_wall_k1",
    "shortcut_unet_k1",
)
# the report's held-out table: the settings of `CHOSEN_ON_SCREEN` but these, which details.md's alone holds
DETAILS_ONLY_HELD_OUT = (
    "flow_unet_reflow_ddpm_k1",
    "flow_unet_ddpm_times_k10",
    "flow_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
    "flow_unet_reflow_warm_k1_temperature0.5",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25",
    "ofp_unet_no_guidance_k1_chained0.15",
    "dmd_unet_k1_temperature0.5",
    "consistency_unet_k1_chained0.75",
    "flow_unet_k1_chained0.75",
    "flow_unet_reflow_warm_k1_chained0.25",
    "flow_unet_reflow_warm_k1_temperature0.75_chained0.25",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_correlated1",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_candidates16",
    "flow_unet_reflow_warm_k1_chained0.25_candidates16",
    "consistency_unet_ddpm_times_k1_chained0.75",
    "consistency_unet_k1_chained0.75_stall0.08_stallcandidates16",
    "consistency_unet_ddpm_times_equal_budget_k1_chained0.75_stall0.08_stallcandidates16",
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16",
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.25",
    "consistency_unet_ddpm_times_from_teacher10000_k1_chained0.75_stall0.08_stallcandidates16",
    *SEEDED_LARGE_EVAL,
)
# the report's own GIFs: diffusion against regression, and the best flow policies at 10 calls and at one
SUMMARY_GIFS = (REFERENCE, "regression_unet", "flow_unet_k10", "flow_unet_reflow_warm_k1_temperature0.5")
# success and average max reward against NFE: each family's settings, by NFE
NFE_CURVES = {
    "flow_unet (Euler K)": ["flow_unet_k1", "flow_unet_k2", "flow_unet_k4", "flow_unet_k10"],
    "flow_unet at DDPM's times (Euler K)": [f"flow_unet_ddpm_times_k{k}" for k in (1, 2, 4, 10)],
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
    "consistency_unet (K jumps)": ["consistency_unet_k1", "consistency_unet_k2"],
    "ofp_unet, self-consistency alone (K jumps)": ["ofp_unet_no_guidance_k1", "ofp_unet_no_guidance_k2"],
}


def success_interval(successes: list[bool]) -> tuple[float, float, float]:
    k, n = sum(successes), len(successes)
    posterior = beta(k + 1, n - k + 1)
    return 100 * k / n, 100 * posterior.ppf(0.16), 100 * posterior.ppf(0.84)


NEAR_MISS, FAR_OFF = 0.9, 0.5  # max reward at or above which a failed episode ended just short; below: far off


def far_off(result: dict, n: int | None = None) -> set[int]:
    """The indices, among `result`'s first `n` episodes (all by default), of those that ended far off (max
    reward < FAR_OFF): failures all, as a success has max reward 1."""
    return {i for i, m in enumerate(result["max_rewards"][:n]) if m < FAR_OFF}


def outcome_cells(result: dict) -> str:
    """The failed episodes that ended just short (max reward >= NEAR_MISS) and far off (`far_off`): table cells."""
    failed = [m for m, ok in zip(result["max_rewards"], result["successes"], strict=True) if not ok]
    return f"{sum(m >= NEAR_MISS for m in failed)} | {len(far_off(result))}"


def gif_row(setting: str, result: dict) -> str:
    """A gallery row: each of the evaluation's GIFs (its first rollouts, paths relative to the repository) with
    the episode's env seed, outcome and max reward."""
    cells = [
        f"![]({Path(gif).relative_to('report')})<br>{seed}: {'success' if ok else 'failure'}, max reward {reward:.2f}"
        for gif, seed, ok, reward in zip(
            result["gifs"],
            range(result["env_seeds"][0], result["env_seeds"][1] + 1),
            result["successes"],
            result["max_rewards"],
            strict=False,
        )
    ]
    return f"| {setting} | {' | '.join(cells)} |"


def only_counts(result: dict, reference: dict) -> tuple[int, int]:
    """(episodes only `result` succeeds on, only `reference` does), on their shared env seeds."""
    n = min(result["n_episodes"], reference["n_episodes"])
    pairs = list(zip(result["successes"][:n], reference["successes"][:n], strict=True))
    return sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)


def sign_test_p(only: int, only_ref: int) -> str:
    """The two-sided exact sign test's p on the episodes only one of two settings succeeds on, as a table cell."""
    p = binomtest(only, only + only_ref).pvalue if only + only_ref else 1.0
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def reward_difference(pairs: list[tuple[dict, dict]]) -> str:
    """The mean of each episode's max reward minus its reference's on the env seeds both ran, pooled over the
    (result, reference) `pairs`, with the paired t 95% interval: a table cell."""
    differences = [
        a - b
        for result, reference in pairs
        for a, b in zip(result["max_rewards"], reference["max_rewards"], strict=False)
    ]
    mean = statistics.fmean(differences)
    half = t.ppf(0.975, len(differences) - 1) * statistics.stdev(differences) / len(differences) ** 0.5
    return f"{mean:+.3f} ({mean - half:+.3f} to {mean + half:+.3f})"


def sign_test_cells(result: dict, reference: dict) -> str:
    """Episodes only `result` succeeds on, only `reference` does (on their shared env seeds), and the two-sided
    exact sign test's p on them: as table cells."""
    only, only_ref = only_counts(result, reference)
    return f"{only} | {only_ref} | {sign_test_p(only, only_ref)}"


def paired_cells(result: dict, reference: dict) -> str:
    """Shared env seeds, both succeed, only `result`, only `reference`, sign test p: as table cells."""
    n = min(result["n_episodes"], reference["n_episodes"])
    both = sum(a and b for a, b in zip(result["successes"][:n], reference["successes"][:n], strict=True))
    return f"{n} | {both} | {sign_test_cells(result, reference)}"


def paired_row(setting: str, result: dict, reference: dict) -> str:
    """One row of the paired table: `result` against `reference` on the env seeds both ran."""
    return f"| {setting} | {result['step']} | {paired_cells(result, reference)} |"


def inherited(results_dir: Path, training_run: str) -> dict:
    """The training steps and wall time a run builds on, from `results_dir`/train_<run>.json files: a
    warm-started run's teacher's (its warm_start), and the own training (up to the checkpoint used), reflow pairs
    and warm start of each run whose checkpoint it builds on (`settings.builds_on`), and so on down the chain of
    checkpoints the configs name (a warm start's teacher counted as its record has it); a run reached twice counts
    once, with the most steps of it used (the warm student's 15,000 teacher steps are within the teacher's
    20,000)."""
    used: dict[str, tuple[int, float]] = {}  # run -> (steps, wall_s)

    def use(run: str, steps: int, wall_s: float) -> None:
        if steps > used.get(run, (0, 0.0))[0]:
            used[run] = (steps, wall_s)

    def use_start(info: dict) -> None:
        if "warm_start" in info:
            warm = info["warm_start"]
            use(warm["run"], warm["steps"], warm["wall_s"])

    def use_sources(run: str) -> None:
        for source, step in builds_on(run):
            info = json.loads((results_dir / f"train_{source}.json").read_text())
            if step is None:
                use(source, info["steps_done"], info["wall_s"])
            else:  # a checkpoint along its training: the segments up to it, after its pairs were drawn
                wall = sum(s["wall_s"] for s in info["segments"] if s["to_step"] <= step)
                use(source, step, wall + info.get("reflow_pairs", {}).get("wall_s", 0.0))
            use_start(info)
            use_sources(source)

    path = results_dir / f"train_{training_run}.json"
    use_start(json.loads(path.read_text()) if path.exists() else {})
    use_sources(training_run)
    return {"steps": sum(steps for steps, _ in used.values()), "wall_s": sum(wall for _, wall in used.values())}


def own_reference(setting: str) -> str:
    """DDPM-100 of `setting`'s training seed: "flow_unet_seed1001_k10" -> "diffusion_seed1001_ddpm100"."""
    return seeded_setting(REFERENCE, training_seed(SETTINGS[setting][0]))


def large_eval_table(results: dict[str, dict], results_dir: Path) -> list[str]:
    """The 500-episode table: each setting's success, average max reward, failures just short and far off
    (`outcome_cells`) and paired comparison with DDPM-100 of its training seed (`own_reference`; left empty
    where that has no result); train steps count the training a run builds on (`inherited`, recorded in
    `results_dir`)."""
    rows = [
        f"| setting | NFE / chunk | train steps | success % (68% interval) | avg max reward "
        f"| failed, max reward >= {NEAR_MISS} | failed, < {FAR_OFF} | shared env seeds "
        f"| both succeed | only this one | only {REFERENCE} of its seed | sign test p |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for setting, r in results.items():
        rate, lo, hi = success_interval(r["successes"])
        reference = own_reference(setting)
        paired = paired_cells(r, results[reference]) if reference in results and setting != reference else "| | | |"
        rows.append(
            f"| {setting} | {nfe(setting)} | {r['step'] + inherited(results_dir, r['training_run'])['steps']} "
            f"| {rate:.1f} ({lo:.1f}-{hi:.1f}) "
            f"| {r['avg_max_reward']:.3f} | {outcome_cells(r)} | {paired} |"
        )
    return rows


SCREEN_EPISODES = 100  # the first env seeds of a 500-episode evaluation: the 100-episode screen's
# the one-call finalists' settings, repeated with each training seed -> the setting each changes
CHAINED = "flow_unet_reflow_warm_k1_temperature0.5_chained0.25"
FINALIST_CHANGES = {
    CHAINED: "flow_unet_reflow_warm_k1_temperature0.5",
    f"{CHAINED}_stall0.08": CHAINED,
    f"{CHAINED}_stall0.08_stallcandidates16": f"{CHAINED}_stall0.08",
    "flow_unet_k1_chained0.75_stall0.08_stallcandidates16": "flow_unet_k1_chained0.75",
}
# settings chosen on the screen (or, as the student of diffusion's pairs, flow at DDPM's times and its students, set
# before it) -> the setting each changes; both, and DDPM-100, compared on the env seeds the screen did not use
CHOSEN_ON_SCREEN = {
    "flow_unet_reflow_warm_k1_temperature0.5": "flow_unet_reflow_warm_k1",
    "flow_unet_reflow_ddpm_k1": "flow_unet_reflow_k1",
    "flow_unet_ddpm_times_k10": "flow_unet_k10",
    "flow_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16": (
        "flow_unet_k1_chained0.75_stall0.08_stallcandidates16"
    ),
    "flow_unet_reflow_warm_ddpm_times_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16": (
        f"{CHAINED}_stall0.08_stallcandidates16"
    ),
    "dmd_unet_k1_temperature0.5": "flow_unet_reflow_warm_k1_temperature0.5",
    "flow_unet_k1_chained0.75": "flow_unet_k1",
    "consistency_unet_k1_chained0.75": "consistency_unet_k1",
    "consistency_unet_k1_chained0.75_stall0.08_stallcandidates16": "consistency_unet_k1_chained0.75",
    "consistency_unet_ddpm_times_k1_chained0.75": "consistency_unet_k1_chained0.75",
    "consistency_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16": (
        "consistency_unet_ddpm_times_k1_chained0.75"
    ),
    "consistency_unet_ddpm_times_equal_budget_k1_chained0.75_stall0.08_stallcandidates16": (
        "consistency_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16"
    ),
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16": (
        "consistency_unet_ddpm_times_equal_budget_k1_chained0.75_stall0.08_stallcandidates16"
    ),
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.25": (
        "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16"
    ),
    "consistency_unet_ddpm_times_from_teacher10000_k1_chained0.75_stall0.08_stallcandidates16": (
        "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16"
    ),
    "ofp_unet_no_guidance_k1_chained0.15": "ofp_unet_no_guidance_k1",
    "flow_unet_reflow_warm_k1_chained0.25": "flow_unet_reflow_warm_k1",
    "flow_unet_reflow_warm_k1_temperature0.75_chained0.25": "flow_unet_reflow_warm_k1_temperature0.5_chained0.25",
    f"{CHAINED}_stall0.08_correlated1": f"{CHAINED}_stall0.08",
    f"{CHAINED}_stall0.08_candidates16": f"{CHAINED}_stall0.08",
    "flow_unet_reflow_warm_k1_chained0.25_candidates16": "flow_unet_reflow_warm_k1_chained0.25",
    **FINALIST_CHANGES,
    **{
        seeded_setting(setting, seed): seeded_setting(changed, seed)
        for setting, changed in FINALIST_CHANGES.items()
        for seed in EXTRA_SEEDS
    },
}


def held_out(result: dict) -> dict:
    """A 500-episode `result`'s episodes on its env seeds after the screen's (`SCREEN_EPISODES`): their
    n_episodes, env_seeds, successes, max_rewards and avg_max_reward."""
    max_rewards = result["max_rewards"][SCREEN_EPISODES:]
    return {
        "n_episodes": result["n_episodes"] - SCREEN_EPISODES,
        "env_seeds": [result["env_seeds"][0] + SCREEN_EPISODES, result["env_seeds"][1]],
        "successes": result["successes"][SCREEN_EPISODES:],
        "max_rewards": max_rewards,
        "avg_max_reward": statistics.fmean(max_rewards),
    }


def held_out_table(results: dict[str, dict], hidden: tuple[str, ...] = ()) -> list[str]:
    """Each `CHOSEN_ON_SCREEN` setting with 500-episode results but those `hidden`, on the env seeds the screen
    did not use: its success, average max reward and failures (`outcome_cells`), paired with the setting it
    changes (shown or not) and with DDPM-100 of its training seed (`own_reference`, `sign_test_cells`; left
    empty where that has no result)."""
    rows = [
        f"| setting | changes | env seeds | success % (68% interval) | avg max reward | failed, max reward >= "
        f"{NEAR_MISS} | failed, < {FAR_OFF} | only this one | only the one it changes | sign test p "
        f"| only this one | only {REFERENCE} of its seed | sign test p |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    chosen = {s: base for s, base in CHOSEN_ON_SCREEN.items() if s in results and base in results and s not in hidden}
    if REFERENCE not in results:
        return rows
    held = {s: held_out(r) for s, r in results.items()}
    for setting, base in {REFERENCE: None, **chosen}.items():
        r = held[setting]
        rate, lo, hi = success_interval(r["successes"])
        seeds = f"{r['env_seeds'][0]}-{r['env_seeds'][1]}"
        reference = own_reference(setting)
        against_reference = sign_test_cells(r, held[reference]) if reference in held else "| |"
        against = f"{sign_test_cells(r, held[base])} | {against_reference}" if base else "| | | | |"
        rows.append(
            f"| {setting} | {base or ''} | {seeds} | {rate:.1f} ({lo:.1f}-{hi:.1f}) "
            f"| {r['avg_max_reward']:.3f} | {outcome_cells(r)} | {against} |"
        )
    return rows


def seed_table(finals: dict[str, dict], n_episodes: int = 100) -> list[str]:
    """Each repeated setting's final `n_episodes`-episode success and average max reward for each training seed
    (a seed without that result is left empty), the mean and standard deviation of the success rate over the
    seeds that have it, and its pairing with DDPM-100 of the same seed: the episodes only one of the two
    succeeds on, per seed ("–" where either lacks the result), the sign test on their sums over the seeds, and
    the difference in max reward over the seeds' episodes (`reward_difference`)."""
    digits = 0 if n_episodes <= 100 else 1  # 400 episodes move a rate by 0.25 points
    rows = [
        "| setting | "
        + " | ".join(f"seed {seed}: success %, avg max reward" for seed in TRAINING_SEEDS)
        + f" | seeds | success % over seeds (mean ± sd) | only this one / only {REFERENCE} of its seed "
        f"| sign test p, summed over seeds | max reward minus {REFERENCE}'s of its seed, episodes pooled "
        "(paired t 95% interval) |",
        "|---|" + "---:|" * (len(TRAINING_SEEDS) + 5),
    ]

    def final(setting: str, seed: int) -> dict | None:
        r = finals.get(seeded_setting(setting, seed))
        return r if r is not None and r["n_episodes"] == n_episodes else None

    for setting in [s for names in SEEDED.values() for s in names]:
        results = [final(setting, seed) for seed in TRAINING_SEEDS]
        rates = [None if r is None else 100 * sum(r["successes"]) / r["n_episodes"] for r in results]
        cells = [
            "" if r is None else f"{rate:.{digits}f}, {r['avg_max_reward']:.3f}"
            for rate, r in zip(rates, results, strict=True)
        ]
        ran = [rate for rate in rates if rate is not None]
        spread = f"{statistics.mean(ran):.1f} ± {statistics.stdev(ran):.1f}" if len(ran) > 1 else ""
        references = [final(REFERENCE, seed) for seed in TRAINING_SEEDS]
        counts = [  # per seed, None where it or its DDPM-100 lacks the result
            only_counts(r, ref) if r is not None and ref is not None else None
            for r, ref in zip(results, references, strict=True)
        ]
        paired = [c for c in counts if c is not None]
        pairs, pooled, reward = "", "", ""
        if setting != REFERENCE and paired:
            pairs = ", ".join("–" if c is None else f"{c[0]}/{c[1]}" for c in counts)
            pooled = sign_test_p(sum(a for a, _ in paired), sum(b for _, b in paired))
            reward = reward_difference(
                [(r, ref) for r, ref in zip(results, references, strict=True) if r is not None and ref is not None]
            )
        rows.append(f"| {setting} | {' | '.join(cells)} | {len(ran)} | {spread} | {pairs} | {pooled} | {reward} |")
    return rows


def plot_nfe(finals: dict[str, dict], path: Path) -> None:
    """Success (with its 68% interval) and average max reward of the final checkpoints against NFE; each
    family's points are shifted by a few percent in NFE so that the one-step points stay apart."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, ((label, curve), marker) in enumerate(zip(NFE_CURVES.items(), "osD^vPX*", strict=True)):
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


# the far-off overlap table: DDPM-100 and the one-call finalist of each training seed, flow K = 10, the shipped student
FINALIST = "flow_unet_k1_chained0.75_stall0.08_stallcandidates16"
FAR_OFF_OVERLAP = (
    *(seeded_setting(REFERENCE, seed) for seed in TRAINING_SEEDS),
    "flow_unet_k10",
    *(seeded_setting(FINALIST, seed) for seed in TRAINING_SEEDS),
    f"{CHAINED}_stall0.08_stallcandidates16",
)


def far_off_overlap_table(results: dict[str, dict], settings: tuple[str, ...] = FAR_OFF_OVERLAP) -> list[str]:
    """Of `settings` with results, a row each: its far-off episodes, and for each other setting (the column
    numbered as its row) the env seeds far off with both, beside the count expected if the two failed
    independently (the product of their far-off counts over the env seeds both ran, divided by their number)."""
    shown = [s for s in settings if s in results]
    rows = [
        "| | setting | far off | " + " | ".join(str(i + 1) for i in range(len(shown))) + " |",
        "|---:|---|---:|" + "---:|" * len(shown),
    ]
    for i, a in enumerate(shown):
        cells = []
        for b in shown:
            n = min(results[a]["n_episodes"], results[b]["n_episodes"])
            fa, fb = far_off(results[a], n), far_off(results[b], n)
            cells.append("" if a == b else f"{len(fa & fb)} ({len(fa) * len(fb) / n:.1f})")
        rows.append(f"| {i + 1} | {a} | {len(far_off(results[a]))} | {' | '.join(cells)} |")
    return rows


def failures_table(failures: dict) -> list[str]:
    """scripts/pusht_failures.py's counts (results/pusht_failures.json), a row per setting: of its far-off env
    seeds on 500 episodes, those far off again when rolled out once more, and what their block did."""
    still = f"block_moved_less_than_{failures['still_px']:g}_px"
    rows = [
        f"| setting | far off on 500 episodes | far off again | of those: block at a wall from the start "
        f"| pushed to a wall | block moved < {failures['still_px']:g} px |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for setting, entry in failures["settings"].items():
        c = entry["counts"]
        rows.append(
            f"| {setting} | {c['far_off_in_evaluation']} | {c['far_off_again']} | {c['block_at_wall_from_the_start']} "
            f"| {c['block_pushed_to_a_wall']} | {c[still]} |"
        )
    return rows
