"""The margins of the tests that train: every check of tests/learned_checks.py over seeds and torch threads.

    python scripts/measure_test_margins.py [--seeds 0 1 2 3 4] [--threads 1 2] [--checks fork_flow_unet ...]
        [--output report/results/test_margins]

Runs each check's training with every seed and thread count (the tests run seed 0 with 1 thread) and writes
OUTPUT.json (every value) and OUTPUT.md (per bounded quantity: its bound, the worst value, the mean and the
worst margin), with the machine and the command. Run it with nothing else on the cores: it takes minutes.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from learned_checks import CHECKS  # noqa: E402

from lerobot_flowpolicies.study.machine import describe_machine, git_revision  # noqa: E402


def summary_rows(runs: list[dict]) -> list[dict]:
    """Per check and bounded quantity: the bound, the worst value (nearest its bound), the mean, the margin."""
    rows = []
    for name, check in CHECKS.items():
        for quantity, bound in check.bounds.items():
            values = [r["values"][quantity] for r in runs if r["check"] == name]
            if not values:
                continue
            worst = min(values, key=bound.margin)
            rows.append(
                {
                    "check": name,
                    "quantity": quantity,
                    "bound": str(bound),
                    "worst": worst,
                    "mean": statistics.fmean(values),
                    "worst_margin": bound.margin(worst),
                    "runs": len(values),
                    "all_hold": all(bound.holds(v) for v in values),
                }
            )
    return rows


def markdown(rows: list[dict], header: str) -> str:
    lines = [
        header,
        "",
        "| check | quantity | bound | worst | mean | worst margin | runs | all hold |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    lines += [
        f"| {r['check']} | {r['quantity']} | {r['bound']} | {r['worst']:.3f} | {r['mean']:.3f} | "
        f"{r['worst_margin']:.3f} | {r['runs']} | {'yes' if r['all_hold'] else '**no**'} |"
        for r in rows
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--checks", nargs="+", choices=sorted(CHECKS), default=list(CHECKS))
    parser.add_argument("--output", type=Path, default=REPO / "report/results/test_margins")
    args = parser.parse_args(argv)
    command = "python scripts/measure_test_margins.py " + " ".join(sys.argv[1:] if argv is None else argv)
    runs = []
    jobs = [(name, threads, seed) for name in args.checks for threads in args.threads for seed in args.seeds]
    for name, threads, seed in tqdm(jobs, desc="test margins"):
        torch.set_num_threads(threads)
        start = time.perf_counter()
        values, _ = CHECKS[name].run(seed=seed)
        runs.append(
            {"check": name, "threads": threads, "seed": seed, "values": values, "wall_s": time.perf_counter() - start}
        )
    rows = summary_rows(runs)
    machine = describe_machine()
    header = (
        f"Worst value of each quantity the training tests bound, over seeds {args.seeds} and torch threads "
        f"{args.threads} (the tests: seed 0, 1 thread). Machine: {machine}. Command: `{command.strip()}`."
    )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "command": command.strip(),
        "machine": machine,
        "git_revision": git_revision(REPO),
        "rows": rows,
        "runs": runs,
    }
    args.output.with_suffix(".json").write_text(json.dumps(result, indent=1))
    args.output.with_suffix(".md").write_text(markdown(rows, header))
    print(markdown(rows, header))
    failing = [f"{r['check']}.{r['quantity']}" for r in rows if not r["all_hold"]]
    if failing:
        print(f"Bounds that did not hold in every run: {', '.join(failing)}")


if __name__ == "__main__":
    main()
