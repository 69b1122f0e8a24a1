"""The 2D point-cloud study: how coupling and the predicted quantity change what a flow does in 1 step vs 1000.

    python toy_flows/run.py            # the full study (about 10 minutes on 2 CPU cores)
    python toy_flows/run.py --quick    # a few hundred steps per method, for tests

Methods (all the same MLP, the same steps, batch size and learning rate):
  fm            stage 1: flow matching, independent coupling (Alg. 1), Euler sampling (Alg. 2)
  ot_minibatch  stage 2: flow matching on minibatch OT pairs (POT's exact plan inside each batch)
  ot_global     stage 2: flow matching on the OT plan over all 3000 points (fixed pairs)
  reflow        stage 3: fm's weights retrained on pairs (x0, fm's 100-step ODE solution from x0)
  meanflow      stage 4: MeanFlow (Alg. 3, jvp), one-step sampling (Alg. 4) and multi-step
  ours          a one-step generator trained on fresh noise against re-solved OT pairs (pipeline.py)
Writes figures to report/figures/toy_flows/ and the table to report/results/toy_flows.{md,json}.
"""

import argparse
import copy
import json
import time
from pathlib import Path

import torch
from tqdm import tqdm

from toy_flows import visualize
from toy_flows.data import N_POINTS, ToyData, load_target
from toy_flows.model import MLP
from toy_flows.optimal_transport import coupling_cost, minibatch_pairing, sample_plan, wasserstein
from toy_flows.pipeline import (
    TrainConfig,
    fixed_pairs,
    generate,
    independent_pairs,
    minibatch_ot_pairs,
    train_flow_matching,
    train_meanflow,
    train_ot_generator,
)

REPO = Path(__file__).resolve().parents[1]
NFE_GRID = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1000)
REFLOW_PAIR_STEPS = 100


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0, help="seed for the data, the noise and every training run")
    p.add_argument("--target", type=Path, default=None, help="an (N, 2) .npy of target points (default: 5 clusters)")
    p.add_argument("--steps", type=int, default=5000, help="training steps per method")
    p.add_argument("--batch-size", type=int, default=256, help="training batch size (and minibatch-OT size)")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--ot-batch-sizes",
        type=int,
        nargs="+",
        default=[16, 64, 256, 1024],
        help="minibatch-OT sizes compared with the global plan (flows trained for those <= 256)",
    )
    p.add_argument("--n-points", type=int, default=N_POINTS, help="source and (repeated) target points")
    p.add_argument("--quick", action="store_true", help="300 steps, 500 points, a short NFE grid: for tests")
    p.add_argument("--figures", type=Path, default=REPO / "report/figures/toy_flows")
    p.add_argument("--results", type=Path, default=REPO / "report/results")
    args = p.parse_args(argv)
    if args.quick:
        args.steps, args.n_points, args.ot_batch_sizes = 300, 500, [16, 256]
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    args.figures.mkdir(parents=True, exist_ok=True)
    args.results.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(min(2, torch.get_num_threads()))
    data = ToyData.make(args.seed, load_target(args.target) if args.target else None, args.n_points)
    cfg = TrainConfig(args.steps, args.batch_size, args.lr, args.seed)
    nfe_grid = (1, 2, 10, 1000) if args.quick else NFE_GRID
    x0, x1 = data.x0, data.x1

    floor = data.perfect_sample(args.seed + 1)
    results = {
        "floor": {"n": len(floor), "w2": wasserstein(floor, x1), "w1": wasserstein(floor, x1, p=1)},
        "methods": {},
        "settings": vars(args)
        | {"figures": str(args.figures), "results": str(args.results), "target": str(args.target)},
    }

    # Stage 2's question: how optimal is a minibatch plan, compared with the plan over all the points?
    _, _, j_global = sample_plan(x0, x1)
    study = []
    for bs in [*args.ot_batch_sizes, len(x0)]:
        j = j_global if bs == len(x0) else minibatch_pairing(x0, x1, bs, args.seed)
        study.append(
            {
                "batch_size": bs,
                "coupling_cost": coupling_cost(x0, x1, j),
                "pairs_as_global_plan": float((j == j_global).float().mean()),
            }
        )
    study.insert(
        0,
        {
            "batch_size": 1,
            "coupling_cost": coupling_cost(x0, x1, torch.arange(len(x0))),
            "pairs_as_global_plan": float((torch.arange(len(x0)) == j_global).float().mean()),
        },
    )

    methods: dict[str, dict] = {}

    def new_model(n_times: int) -> MLP:
        torch.manual_seed(args.seed)  # every method starts from the same seeded initialisation
        return MLP(n_times)

    def add(name, kind, model, train_s, pair_nfe=0, label=None):
        methods[name] = {
            "kind": kind,
            "model": model,
            "train_s": train_s,
            "pair_nfe": pair_nfe,
            "label": label or name,
        }

    fm = new_model(1)
    add(
        "fm",
        "velocity",
        fm,
        train_flow_matching(fm, independent_pairs(data), cfg, "stage 1: fm"),
        label="stage 1: flow matching",
    )
    for row in study:
        bs = row["batch_size"]
        if bs == 1 or bs > args.batch_size and bs != len(x0):
            continue
        model = new_model(1)
        if bs == len(x0):
            seconds = train_flow_matching(model, fixed_pairs(x0, x1[j_global]), cfg, "stage 2: global OT")
            add("ot_global", "velocity", model, seconds, label="stage 2: OT, global plan")
        else:
            seconds = train_flow_matching(
                model,
                minibatch_ot_pairs(data),
                TrainConfig(**vars(cfg) | {"batch_size": bs}),
                f"stage 2: OT batch {bs}",
            )
            if bs == args.batch_size:
                add("ot_minibatch", "velocity", model, seconds, label=f"stage 2: OT, minibatch {bs}")
        row["w2_1_step"] = wasserstein(generate("velocity", model, x0, 1), x1)
        row["w2_1000_steps"] = wasserstein(generate("velocity", model, x0, 1000), x1)

    start = time.perf_counter()
    reflow_targets = generate("velocity", fm, x0, REFLOW_PAIR_STEPS)
    pair_seconds = time.perf_counter() - start
    reflow = copy.deepcopy(fm)
    seconds = train_flow_matching(reflow, fixed_pairs(x0, reflow_targets), cfg, "stage 3: reflow")
    add(
        "reflow",
        "velocity",
        reflow,
        seconds + pair_seconds,
        pair_nfe=REFLOW_PAIR_STEPS,
        label="stage 3: reflow (1-rectified)",
    )

    meanflow = new_model(2)
    add(
        "meanflow",
        "meanflow",
        meanflow,
        train_meanflow(meanflow, independent_pairs(data), cfg),
        label="stage 4: MeanFlow",
    )
    ours = new_model(0)
    add("ours", "one_step", ours, train_ot_generator(ours, data, cfg), label="ours: OT generator (1 step)")

    curves, rows = {}, []
    for name, m in tqdm(methods.items(), desc="evaluating (W2 vs NFE, figures)", unit="method"):
        grid = (1,) if m["kind"] == "one_step" else nfe_grid
        curves[m["label"]] = [(k, wasserstein(generate(m["kind"], m["model"], x0, k), x1)) for k in grid]
        for k in sorted({1, grid[-1]}):
            fixed, fresh = (
                generate(m["kind"], m["model"], x0, k),
                generate(m["kind"], m["model"], data.fresh_noise, k),
            )
            rows.append(
                {
                    "method": name,
                    "label": m["label"],
                    "nfe": k,
                    "w2_fixed_x0": wasserstein(fixed, x1),
                    "w2_fresh_noise": wasserstein(fresh, x1),
                    "w1_fixed_x0": wasserstein(fixed, x1, p=1),
                    "w1_fresh_noise": wasserstein(fresh, x1, p=1),
                    "train_s": m["train_s"],
                    "pair_generation_nfe": m["pair_nfe"],
                }
            )
            traj = generate(m["kind"], m["model"], x0, k, return_trajectory=True)
            visualize.plot(
                x0,
                x1,
                traj[-1],
                traj,
                f"{m['label']}, {k} step{'s' * (k > 1)}: W2 {rows[-1]['w2_fixed_x0']:.3f}",
                args.figures / f"{name}_{k}_steps.png",
            )

    mapped = generate("one_step", ours, visualize.grid().reshape(-1, 2), 1).reshape(visualize.grid().shape)
    visualize.plot_map_grid(visualize.grid(), mapped, data.target_points, args.figures / "ours_map_grid.png")
    nearest = torch.cdist(generate("one_step", ours, data.fresh_noise, 1), data.target_points).min(dim=1).values
    results["ours_nearest_target_distance"] = {
        "median": float(nearest.median()),
        "p90": float(nearest.quantile(0.9)),
        "fraction_within_0.01": float((nearest < 0.01).float().mean()),
    }
    visualize.plot_w2_vs_nfe(curves, results["floor"]["w2"], args.figures / "w2_vs_nfe.png")
    visualize.plot_minibatch_study(study, args.figures / "minibatch_ot_study.png")

    results.update(table=rows, w2_vs_nfe=curves, minibatch_ot_study=study)
    (args.results / "toy_flows.json").write_text(json.dumps(results, indent=1))
    (args.results / "toy_flows.md").write_text(markdown_table(rows, results["floor"], study))
    print(markdown_table(rows, results["floor"], study))
    return results


def markdown_table(rows: list[dict], floor: dict, study: list[dict]) -> str:
    lines = [
        "| method | NFE | W2 (fixed x0) | W2 (fresh noise) | W1 (fixed x0) | W1 (fresh noise) "
        "| train s | pair-gen NFE |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['nfe']} | {r['w2_fixed_x0']:.3f} | {r['w2_fresh_noise']:.3f} "
            f"| {r['w1_fixed_x0']:.3f} | {r['w1_fresh_noise']:.3f} | {r['train_s']:.0f} | {r['pair_generation_nfe']} |"
        )
    lines.append(
        f"| floor: {floor['n']} draws from the target points | - | {floor['w2']:.3f} | | {floor['w1']:.3f} | | | |"
    )
    lines += [
        "",
        "| OT batch size | pair cost E‖x0 − x1‖² | pairs equal to the global plan | W2, 1 step | W2, 1000 steps |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in study:
        w1, w1000 = r.get("w2_1_step"), r.get("w2_1000_steps")
        lines.append(
            f"| {r['batch_size']} | {r['coupling_cost']:.3f} | {r['pairs_as_global_plan']:.3f} | "
            f"{'' if w1 is None else f'{w1:.3f}'} | {'' if w1000 is None else f'{w1000:.3f}'} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
