"""Variants of our one-step OT generator, on the default toy data and budget (5000 steps, batch 256, lr 1e-3).

    python toy_flows/ablation_ours.py [--variants minibatch:0 minibatch:0.5 full:0 full:0.5 full:1 full:1.5 full:2]

A variant is TARGET:WEIGHT. TARGET is what each generated batch is transported to: `minibatch`, a batch of
256 target points drawn with replacement (exact plan, a permutation), or `full`, all the distinct target
points (exact plan, barycentric partners); run.py uses the default, full:1. WEIGHT is the debiasing weight, the
multiple of the W2^2 between two independent generated batches that is subtracted. Prints W2 from the
fixed x0 and from fresh noise (mean ± sd over run.py's 10 draws), and writes
report/results/toy_ablation_ours.json (or --out) and a table (each variant also paired with run.py's
default draw by draw) to the .md beside it and, for the default --out, to report/details.md's `toy_ablation`
block.
"""

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import torch

from lerobot_flowpolicies.study.machine import describe_machine
from lerobot_flowpolicies.study.tables import write_block

REPO = Path(__file__).resolve().parents[1]
if not __package__:  # `python toy_flows/ablation_ours.py` puts toy_flows/ on sys.path, not the repository
    sys.path.insert(0, str(REPO))

from toy_flows.data import ToyData  # noqa: E402
from toy_flows.metrics import distances, paired_cells, paired_difference  # noqa: E402
from toy_flows.model import MLP  # noqa: E402
from toy_flows.optimal_transport import wasserstein  # noqa: E402
from toy_flows.pipeline import TrainConfig, generate_one_step, train_ot_generator  # noqa: E402

DEFAULT_VARIANTS = ("minibatch:0", "minibatch:0.5", "full:0", "full:0.5", "full:1", "full:1.5", "full:2")
RUN_DEFAULT = "full:1"  # run.py's variant
DEFAULT_OUT = REPO / "report/results/toy_ablation_ours.json"
DETAILS = REPO / "report/details.md"


def table(rows: list[dict]) -> str:
    """Markdown: each variant's W2 from the fixed x0 and from fresh noise, and its fresh-noise W2 minus
    `RUN_DEFAULT`'s draw by draw (`paired_difference`) where that variant ran."""
    reference = next((r for r in rows if r["variant"] == RUN_DEFAULT), None)
    lines = [
        "| `TARGET:WEIGHT` | W2, fixed x0 | W2, fresh noise (mean ± sd) | minus "
        f"`{RUN_DEFAULT}`'s, draw by draw (mean ± se) | draws lower | train s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        paired = "| | |"
        if reference is not None and r is not reference:
            paired = f"| {paired_cells(paired_difference(r['w2_fresh_draws'], reference['w2_fresh_draws']))} |"
        lines.append(
            f"| `{r['variant']}` | {r['w2_fixed_x0']:.3f} | {r['w2_fresh']:.3f} ± {r['w2_fresh_sd']:.3f} "
            f"{paired} {r['train_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=[*DEFAULT_VARIANTS])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    torch.set_num_threads(2)
    data, cfg, rows = ToyData.make(0), TrainConfig(args.steps, 256), []
    for variant in args.variants:
        target, weight = variant.split(":")
        torch.manual_seed(0)
        model, start = MLP(0), time.perf_counter()
        train_ot_generator(model, data, cfg, target=target, debias_weight=float(weight))
        with torch.no_grad():
            fixed = wasserstein(generate_one_step(model, data.x0), data.x1)
            fresh = distances([generate_one_step(model, noise) for noise in data.fresh_noise], data.x1, "fresh")
        seconds = time.perf_counter() - start
        rows.append({"variant": variant, "w2_fixed_x0": fixed, **fresh, "train_s": seconds})
        print(
            f"{variant}: W2 fixed x0 {fixed:.3f}, fresh noise {fresh['w2_fresh']:.3f} ± {fresh['w2_fresh_sd']:.3f},"
            f" {seconds:.0f} s",
            flush=True,
        )
    command = shlex.join(["python", "toy_flows/ablation_ours.py", *sys.argv[1:]])
    machine = describe_machine(torch_threads=torch.get_num_threads())
    args.out.write_text(json.dumps({"command": command, "machine": machine, "rows": rows}, indent=1))
    text = table(rows)
    args.out.with_suffix(".md").write_text(text)
    if args.out == DEFAULT_OUT:  # the published results: details.md shows them
        write_block(DETAILS, "toy_ablation", text)
    print(text)


if __name__ == "__main__":
    main()
