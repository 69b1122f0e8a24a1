"""The 2D point-cloud study: how coupling and the predicted quantity change what a flow does in 1 step vs 1000.

    python toy_flows/run.py            # the full study
    python toy_flows/run.py --quick    # a few hundred steps per method, for tests

Methods (all the same MLP, the same steps, batch size and learning rate):
  fm            stage 1: flow matching, independent coupling (Alg. 1), Euler sampling (Alg. 2)
  ot_minibatch  stage 2: flow matching on minibatch OT pairs (POT's exact plan inside each batch)
  ot_global     stage 2: flow matching on the OT plan over all 3000 points (fixed pairs)
  reflow        stage 3: fm's weights retrained on pairs (x0, fm's 100-step ODE solution from x0)
  meanflow      stage 4: MeanFlow (Alg. 3, jvp), one-step sampling (Alg. 4) and multi-step
  dmd           distribution-matching distillation of fm into a one-step generator (DMD, OneDP)
  consistency   consistency distillation of fm (CTM's local form, Consistency Policy), 1 step and more
  ofp           One-Step Flow Policy's self-consistency, no teacher (its self-guidance needs a condition)
  ours          a one-step generator trained on fresh noise against re-solved OT pairs (pipeline.py)
Writes figures to report/figures/toy_flows/ and the tables to report/results/toy_flows.{md,json}.
"""

import argparse
import copy
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from torch import Tensor
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
if not __package__:  # `python toy_flows/run.py` puts toy_flows/ on sys.path, not the repository
    sys.path.insert(0, str(REPO))

from toy_flows import visualize  # noqa: E402
from toy_flows.data import N_FRESH_DRAWS, N_POINTS, ToyData, load_target  # noqa: E402
from toy_flows.metrics import distances, paired_cells, paired_difference  # noqa: E402
from toy_flows.model import MLP  # noqa: E402
from toy_flows.optimal_transport import coupling_cost, minibatch_pairing, sample_plan, wasserstein  # noqa: E402
from toy_flows.pipeline import (  # noqa: E402
    TrainConfig,
    fixed_pairs,
    generate,
    independent_pairs,
    minibatch_ot_pairs,
    train_consistency_distillation,
    train_distribution_matching,
    train_flow_matching,
    train_meanflow,
    train_one_step_flow,
    train_ot_generator,
)

NFE_GRID = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1000)
QUICK_NFE_GRID = (1, 2, 10, 1000)
REFLOW_PAIR_STEPS = 100


@dataclass
class Method:
    """A trained method: `kind` is its sampler in `pipeline.generate` ("velocity", "meanflow" or "one_step"),
    `train_s` its training wall time, `pair_nfe` the network calls spent drawing each of its training pairs."""

    kind: str
    model: MLP
    train_s: float
    label: str
    pair_nfe: int = 0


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
    p.add_argument(
        "--fresh-draws", type=int, default=N_FRESH_DRAWS, help="draws of fresh noise that W2 and W1 average over"
    )
    p.add_argument("--quick", action="store_true", help="300 steps, 500 points, 2 draws, a short NFE grid: for tests")
    p.add_argument("--figures", type=Path, default=REPO / "report/figures/toy_flows")
    p.add_argument("--results", type=Path, default=REPO / "report/results")
    args = p.parse_args(argv)
    if args.quick:
        args.steps, args.n_points, args.ot_batch_sizes, args.fresh_draws = 300, 500, [16, 256], 2
    if args.fresh_draws < 2:
        p.error("--fresh-draws must be at least 2 (W2's spread over the draws is reported)")
    return args


def repo_relative(path: Path) -> str:
    """`path` relative to the repository root where it lies inside it, else absolute."""
    path = path.resolve()
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def recorded_settings(args: argparse.Namespace) -> dict:
    """The command line as the results record it, its paths relative to the repository root."""
    return vars(args) | {
        "figures": repo_relative(args.figures),
        "results": repo_relative(args.results),
        "target": "None" if args.target is None else repo_relative(args.target),
    }


def finite_sample_floor(data: ToyData, seed: int) -> dict:
    """W2 and W1 of a perfect sampler's finite samples (draws from the target points themselves), one
    per draw of fresh noise (draw i from seed + i)."""
    floors = [data.perfect_sample(seed + i) for i in range(len(data.fresh_noise))]
    return {"n": len(floors[0]), "draws": len(floors)} | distances(floors, data.x1)


def minibatch_plan_study(data: ToyData, ot_batch_sizes: list[int], seed: int) -> tuple[list[dict], Tensor]:
    """Stage 2's question: how optimal is a minibatch plan, compared with the plan over all the points?

    Returns one row per batch size (1: independent pairs, then `ot_batch_sizes`, then all the points: the
    global plan) with its pairs' cost and the fraction of pairs equal to the global plan's, and the global
    plan j_global (N,), x0[i] paired with x1[j_global[i]].
    """
    x0, x1 = data.x0, data.x1
    _, _, j_global = sample_plan(x0, x1)
    study = []
    for bs in [*ot_batch_sizes, len(x0)]:
        j = j_global if bs == len(x0) else minibatch_pairing(x0, x1, bs, seed)
        study.append(
            {
                "batch_size": bs,
                "coupling_cost": coupling_cost(x0, x1, j),
                "pairs_as_global_plan": float((j == j_global).float().mean()),
            }
        )
    independent = torch.arange(len(x0))
    study.insert(
        0,
        {
            "batch_size": 1,
            "coupling_cost": coupling_cost(x0, x1, independent),
            "pairs_as_global_plan": float((independent == j_global).float().mean()),
        },
    )
    return study, j_global


def new_model(n_times: int, seed: int) -> MLP:
    """The MLP every method starts from: the same seeded initialisation."""
    torch.manual_seed(seed)
    return MLP(n_times)


def stage_1_flow_matching(data: ToyData, cfg: TrainConfig) -> Method:
    """Flow matching on independent pairs."""
    model = new_model(1, cfg.seed)
    seconds = train_flow_matching(model, independent_pairs(data), cfg, "stage 1: fm")
    return Method("velocity", model, seconds, "stage 1: flow matching")


def stage_2_ot_flows(data: ToyData, cfg: TrainConfig, study: list[dict], j_global: Tensor) -> dict[str, Method]:
    """Flow matching on minibatch OT pairs for each studied batch size up to cfg.batch_size, and on the
    global plan's fixed pairs; adds each flow's W2 at 1 and 1000 steps to its `study` row. Returns the
    flows at cfg.batch_size (`ot_minibatch`) and on the global plan (`ot_global`)."""
    x0, x1 = data.x0, data.x1
    methods = {}
    for row in study:
        bs = row["batch_size"]
        if bs == 1 or bs > cfg.batch_size and bs != len(x0):
            continue
        model = new_model(1, cfg.seed)
        if bs == len(x0):
            seconds = train_flow_matching(model, fixed_pairs(x0, x1[j_global]), cfg, "stage 2: global OT")
            methods["ot_global"] = Method("velocity", model, seconds, "stage 2: OT, global plan")
        else:
            seconds = train_flow_matching(
                model, minibatch_ot_pairs(data), replace(cfg, batch_size=bs), f"stage 2: OT batch {bs}"
            )
            if bs == cfg.batch_size:
                methods["ot_minibatch"] = Method("velocity", model, seconds, f"stage 2: OT, minibatch {bs}")
        row["w2_1_step"] = wasserstein(generate("velocity", model, x0, 1), x1)
        row["w2_1000_steps"] = wasserstein(generate("velocity", model, x0, 1000), x1)
    return methods


def stage_3_reflow(teacher: MLP, data: ToyData, cfg: TrainConfig) -> Method:
    """The teacher's weights retrained on pairs (x0, the teacher's ODE solution from x0); its training
    time includes drawing the pairs."""
    start = time.perf_counter()
    targets = generate("velocity", teacher, data.x0, REFLOW_PAIR_STEPS)
    pair_seconds = time.perf_counter() - start
    model = copy.deepcopy(teacher)
    seconds = train_flow_matching(model, fixed_pairs(data.x0, targets), cfg, "stage 3: reflow")
    return Method(
        "velocity", model, seconds + pair_seconds, "stage 3: reflow (1-rectified)", pair_nfe=REFLOW_PAIR_STEPS
    )


def stage_4_meanflow(data: ToyData, cfg: TrainConfig) -> Method:
    """MeanFlow on independent pairs."""
    model = new_model(2, cfg.seed)
    return Method("meanflow", model, train_meanflow(model, independent_pairs(data), cfg), "stage 4: MeanFlow")


def distribution_matching(teacher: Method, cfg: TrainConfig) -> Method:
    """A one-step generator distilled from the flow `teacher` by distribution matching; its training time
    includes the teacher's."""
    generator, seconds = train_distribution_matching(teacher.model, cfg)
    return Method("one_step", generator, teacher.train_s + seconds, "DMD from stage 1 (1 step)")


def consistency_distillation(teacher: Method, data: ToyData, cfg: TrainConfig) -> Method:
    """The flow `teacher` distilled into jumps u(z, t, t_end) by consistency distillation; its training time
    includes the teacher's."""
    student, seconds = train_consistency_distillation(teacher.model, data, cfg)
    return Method("meanflow", student, teacher.train_s + seconds, "consistency distillation from stage 1")


def one_step_flow(data: ToyData, cfg: TrainConfig) -> Method:
    """One-Step Flow Policy's self-consistency and flow matching on independent pairs, from scratch."""
    model = new_model(2, cfg.seed)
    return Method("meanflow", model, train_one_step_flow(model, independent_pairs(data), cfg), "OFP self-consistency")


def ours_ot_generator(data: ToyData, cfg: TrainConfig) -> Method:
    """Our one-step generator, trained against re-solved OT plans (`pipeline.train_ot_generator`)."""
    model = new_model(0, cfg.seed)
    return Method("one_step", model, train_ot_generator(model, data, cfg), "ours: OT generator (1 step)")


def table_row(name: str, method: Method, data: ToyData, nfe: int) -> dict:
    """W2 and W1 to x1 of `method`'s samples in `nfe` steps, from the fixed x0 and from each draw of fresh
    noise (`*_fresh_noise`: the mean over the draws, `*_sd`: their standard deviation)."""
    fixed = generate(method.kind, method.model, data.x0, nfe)
    fresh = [generate(method.kind, method.model, noise, nfe) for noise in data.fresh_noise]
    return {
        "method": name,
        "label": method.label,
        "nfe": nfe,
        "w2_fixed_x0": wasserstein(fixed, data.x1),
        "w1_fixed_x0": wasserstein(fixed, data.x1, p=1),
        **distances(fresh, data.x1, "fresh_noise"),
        "train_s": method.train_s,
        "pair_generation_nfe": method.pair_nfe,
    }


def one_step_against_flow_matching(rows: list[dict]) -> list[dict]:
    """Each 1-step row's W2 from fresh noise minus stage 1's at 1000 steps (or its grid's last NFE), paired
    draw by draw: the mean difference, its standard error and the draws on which the 1-step row is lower."""
    reference = max((r for r in rows if r["method"] == "fm"), key=lambda r: r["nfe"])
    return [
        {
            "method": r["method"],
            "label": r["label"],
            "reference_nfe": reference["nfe"],
            **paired_difference(r["w2_fresh_noise_draws"], reference["w2_fresh_noise_draws"]),
        }
        for r in rows
        if r["nfe"] == 1 and r["method"] != "fm"
    ]


def plot_samples(name: str, method: Method, data: ToyData, nfe: int, w2: float, figures: Path) -> None:
    """figures/<name>_<nfe>_steps.png: `method`'s samples and trajectories from the fixed x0."""
    traj = generate(method.kind, method.model, data.x0, nfe, return_trajectory=True)
    title = f"{method.label}, {nfe} step{'s' * (nfe > 1)}: W2 {w2:.3f}"
    visualize.plot(data.x0, data.x1, traj[-1], traj, title, figures / f"{name}_{nfe}_steps.png")


def evaluate_methods(
    methods: dict[str, Method], data: ToyData, nfe_grid: tuple[int, ...], figures: Path
) -> tuple[dict[str, list[tuple[int, float]]], list[dict]]:
    """Each method's W2 (from the fixed x0) against NFE over `nfe_grid` (a one-step method: NFE 1 only),
    keyed by label, and its table rows and figures at NFE 1 and at its grid's last NFE."""
    curves, rows = {}, []
    for name, m in tqdm(methods.items(), desc="evaluating (W2 vs NFE, figures)", unit="method"):
        grid = (1,) if m.kind == "one_step" else nfe_grid
        curves[m.label] = [(k, wasserstein(generate(m.kind, m.model, data.x0, k), data.x1)) for k in grid]
        for k in sorted({1, grid[-1]}):
            rows.append(table_row(name, m, data, k))
            plot_samples(name, m, data, k, rows[-1]["w2_fixed_x0"], figures)
    return curves, rows


def plot_ours_map_grid(ours: Method, data: ToyData, figures: Path) -> None:
    """figures/ours_map_grid.png: a regular grid of noise and its image under our one-step map."""
    noise_grid = visualize.grid()
    mapped = generate(ours.kind, ours.model, noise_grid.reshape(-1, 2), 1).reshape(noise_grid.shape)
    visualize.plot_map_grid(noise_grid, mapped, data.target_points, figures / "ours_map_grid.png")


def nearest_target_distance(ours: Method, data: ToyData) -> dict:
    """How far our samples from the first draw of fresh noise land from the nearest target point: median, p90,
    and the fraction within 0.01 (a sample on a target point copies it)."""
    samples = generate(ours.kind, ours.model, data.fresh_noise[0], 1)
    nearest = torch.cdist(samples, data.target_points).min(dim=1).values
    return {
        "median": float(nearest.median()),
        "p90": float(nearest.quantile(0.9)),
        "fraction_within_0.01": float((nearest < 0.01).float().mean()),
    }


def write_results(results: dict, results_dir: Path) -> None:
    """results_dir/toy_flows.json (everything) and toy_flows.md (the tables, also printed)."""
    (results_dir / "toy_flows.json").write_text(json.dumps(results, indent=1))
    tables = markdown_table(
        results["table"], results["floor"], results["one_step_against_flow_matching"], results["minibatch_ot_study"]
    )
    (results_dir / "toy_flows.md").write_text(tables)
    print(tables)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    args.figures.mkdir(parents=True, exist_ok=True)
    args.results.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(min(2, torch.get_num_threads()))
    target = load_target(args.target) if args.target else None
    data = ToyData.make(args.seed, target, args.n_points, args.fresh_draws)
    cfg = TrainConfig(args.steps, args.batch_size, args.lr, args.seed)

    floor = finite_sample_floor(data, args.seed + 1)
    study, j_global = minibatch_plan_study(data, args.ot_batch_sizes, args.seed)
    methods = {"fm": stage_1_flow_matching(data, cfg)}
    methods |= stage_2_ot_flows(data, cfg, study, j_global)
    methods["reflow"] = stage_3_reflow(methods["fm"].model, data, cfg)
    methods["meanflow"] = stage_4_meanflow(data, cfg)
    methods["dmd"] = distribution_matching(methods["fm"], cfg)
    methods["consistency"] = consistency_distillation(methods["fm"], data, cfg)
    methods["ofp"] = one_step_flow(data, cfg)
    methods["ours"] = ours_ot_generator(data, cfg)

    curves, rows = evaluate_methods(methods, data, QUICK_NFE_GRID if args.quick else NFE_GRID, args.figures)
    plot_ours_map_grid(methods["ours"], data, args.figures)
    nearest = nearest_target_distance(methods["ours"], data)
    visualize.plot_w2_vs_nfe(curves, floor, args.figures / "w2_vs_nfe.png")
    visualize.plot_minibatch_study(study, args.figures / "minibatch_ot_study.png")

    results = {
        "floor": floor,
        "methods": {},
        "settings": recorded_settings(args),
        "ours_nearest_target_distance": nearest,
        "table": rows,
        "one_step_against_flow_matching": one_step_against_flow_matching(rows),
        "w2_vs_nfe": curves,
        "minibatch_ot_study": study,
    }
    write_results(results, args.results)
    return results


def markdown_table(rows: list[dict], floor: dict, paired: list[dict], study: list[dict]) -> str:
    draws = floor["draws"]
    lines = [
        f"| method | NFE | W2 (fixed x0) | W2 (fresh noise, mean ± sd of {draws} draws) | W1 (fixed x0) "
        "| W1 (fresh noise) | train s | pair-gen NFE |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['nfe']} | {r['w2_fixed_x0']:.3f} | {r['w2_fresh_noise']:.3f} ± "
            f"{r['w2_fresh_noise_sd']:.3f} | {r['w1_fixed_x0']:.3f} | {r['w1_fresh_noise']:.3f} | {r['train_s']:.0f} "
            f"| {r['pair_generation_nfe']} |"
        )
    lines.append(
        f"| floor: {floor['n']} draws from the target points | - | | {floor['w2']:.3f} ± {floor['w2_sd']:.3f} | "
        f"| {floor['w1']:.3f} | | |"
    )
    lines += [
        "",
        f"| 1 step, against stage 1 at {paired[0]['reference_nfe'] if paired else '-'} steps, same {draws} draws "
        "| W2 difference (mean ± standard error) | draws with a lower W2 |",
        "|---|---:|---:|",
    ]
    lines += [f"| {r['label']} | {paired_cells(r)} |" for r in paired]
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
