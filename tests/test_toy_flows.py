import json

import numpy as np
import pytest
import torch

from lerobot_flowpolicies.flows import meanflow_target
from toy_flows import ablation_ours, run
from toy_flows.data import ToyData, load_target, pentagon_clusters
from toy_flows.metrics import distances, paired_difference
from toy_flows.model import MLP
from toy_flows.optimal_transport import barycentric_partners, coupling_cost, minibatch_pairing, sample_plan, wasserstein
from toy_flows.pipeline import generate, with_interval_input


def test_sample_plan_is_a_permutation_and_lowers_cost():
    data = ToyData.make(seed=0, n=256)
    x0, x1_paired, j = sample_plan(data.x0, data.x1)
    assert sorted(j.tolist()) == list(range(256))
    assert torch.equal(x1_paired, data.x1[j]) and x0 is data.x0
    assert coupling_cost(data.x0, data.x1, j) < 0.5 * coupling_cost(data.x0, data.x1, torch.arange(256))


def test_minibatch_plans_approach_the_global_plan():
    data = ToyData.make(seed=0, n=512)
    _, _, j_global = sample_plan(data.x0, data.x1)
    costs = [coupling_cost(data.x0, data.x1, minibatch_pairing(data.x0, data.x1, b)) for b in (8, 64, 512)]
    assert costs[0] > costs[1] > costs[2]
    assert costs[2] == pytest.approx(coupling_cost(data.x0, data.x1, j_global), rel=1e-6)


def test_barycentric_partners_follow_the_exact_plan_and_descend_w2():
    data = ToyData.make(seed=0, n=256)
    # equal sizes: the plan is a permutation, so the partners are sample_plan's
    assert torch.allclose(barycentric_partners(data.x0, data.x1), sample_plan(data.x0, data.x1)[1], atol=1e-6)
    # 256 points onto the 150 distinct targets: a small step towards the partners lowers W2 to the target
    x, y = data.x0, data.target_points
    step = x + 0.1 * (barycentric_partners(x, y) - x)
    assert wasserstein(step, y) < wasserstein(x, y)


def test_wasserstein_of_a_set_with_itself_is_zero_and_of_a_shift_is_the_shift():
    x = torch.randn(300, 2)
    assert wasserstein(x, x) == pytest.approx(0.0, abs=1e-6)
    assert wasserstein(x, x + torch.tensor([3.0, 4.0])) == pytest.approx(5.0, rel=1e-6)
    assert wasserstein(x, x + torch.tensor([3.0, 4.0]), p=1) == pytest.approx(5.0, rel=1e-6)


def test_distances_are_the_mean_and_spread_of_each_sets_distance():
    x = torch.randn(300, 2)
    d = distances([x + torch.tensor([3.0, 4.0]), x + torch.tensor([0.0, 1.0])], x, "fresh")
    assert d["w2_fresh_draws"] == pytest.approx([5.0, 1.0], rel=1e-6)
    assert d["w2_fresh"] == pytest.approx(3.0, rel=1e-6) and d["w2_fresh_sd"] == pytest.approx(8**0.5, rel=1e-6)
    assert d["w1_fresh"] == pytest.approx(3.0, rel=1e-6)
    assert set(distances([x, x], x)) == {"w2", "w2_sd", "w2_draws", "w1", "w1_sd", "w1_draws"}


def test_a_paired_difference_is_taken_draw_by_draw_and_a_tie_is_not_lower():
    d = paired_difference([0.2, 0.5, 0.4], [0.4, 0.4, 0.4])  # differences -0.2, 0.1, 0.0
    assert d["w2_difference"] == pytest.approx(-0.1 / 3)
    assert d["w2_difference_se"] == pytest.approx((0.07 / 3 / 3) ** 0.5)
    assert (d["draws_lower"], d["draws"]) == (1, 3)


def test_the_ablation_table_pairs_each_variant_with_run_pys_default():
    def row(variant: str, draws: list[float]) -> dict:
        mean = sum(draws) / 2
        return {
            "variant": variant,
            "w2_fixed_x0": 0.3,
            "w2_fresh": mean,
            "w2_fresh_sd": 0.1,
            "w2_fresh_draws": draws,
            "train_s": 90,
        }

    lines = ablation_ours.table([row("full:0", [0.6, 0.3]), row("full:1", [0.4, 0.4])]).splitlines()
    assert lines[2] == "| `full:0` | 0.300 | 0.450 ± 0.100 | +0.050 ± 0.150 | 1 of 2 | 90 |"
    assert lines[3] == "| `full:1` | 0.300 | 0.400 ± 0.100 | | | 90 |"


def test_data_is_fixed_by_the_seed_and_repeats_the_target():
    a, b = ToyData.make(seed=3), ToyData.make(seed=3)
    assert torch.equal(a.x0, b.x0) and torch.equal(a.x1, b.x1) and torch.equal(a.fresh_noise, b.fresh_noise)
    assert a.fresh_noise.shape == (10, 3000, 2) and not torch.equal(a.fresh_noise[0], a.fresh_noise[1])
    assert not torch.equal(a.x0, a.fresh_noise[0])
    # draw i from seed + 10000 + i: draw 0 is the single draw that earlier results used
    assert torch.equal(a.fresh_noise[2], torch.randn(3000, 2, generator=torch.Generator().manual_seed(3 + 10_002)))
    assert a.x0.shape == a.x1.shape == (3000, 2) and len(a.target_points) == 150
    assert len(torch.unique(a.x1, dim=0)) == 150


def test_load_target_rejects_bad_arrays(tmp_path):
    np.save(tmp_path / "bad.npy", np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"\(N >= 2, 2\)"):
        load_target(tmp_path / "bad.npy")


def test_generate_one_euler_step_is_x0_plus_v():
    model = MLP(1)
    x0 = torch.randn(50, 2)
    with torch.no_grad():
        torch.testing.assert_close(generate("velocity", model, x0, 1), x0 + model(x0, torch.zeros(50)))
    with pytest.raises(ValueError, match="exactly one"):
        generate("one_step", MLP(0), x0, 2)


def test_meanflow_jvp_on_the_toy_mlp_matches_finite_differences():
    model = MLP(2).double()
    z, v = torch.randn(16, 2, dtype=torch.float64), torch.randn(16, 2, dtype=torch.float64)
    t, t_end = torch.rand(16, dtype=torch.float64) * 0.5, torch.full((16,), 0.8, dtype=torch.float64)
    u, u_target = meanflow_target(model, z, t, t_end, v)
    h = 1e-6
    du_dt = (model(z + h * v, t + h, t_end) - model(z - h * v, t - h, t_end)) / (2 * h)
    torch.testing.assert_close(u_target, v + (t_end - t)[:, None] * du_dt, rtol=1e-6, atol=1e-8)


@pytest.mark.slow
def test_run_quick_writes_every_figure_and_the_table(tmp_path):
    target = tmp_path / "target.npy"
    np.save(target, pentagon_clusters(n=60, seed=1))
    results = run.main(
        [
            "--quick",
            "--target",
            str(target),
            "--figures",
            str(tmp_path / "fig"),
            "--results",
            str(tmp_path / "res"),
        ]
    )
    methods = ("fm", "ot_minibatch", "ot_global", "reflow", "meanflow", "consistency", "ofp")
    expected = {f"{m}_{k}_steps.png" for m in methods for k in (1, 1000)} | {
        "ours_1_steps.png",
        "dmd_1_steps.png",
        "ours_map_grid.png",
        "w2_vs_nfe.png",
        "minibatch_ot_study.png",
    }
    assert expected <= {p.name for p in (tmp_path / "fig").iterdir()}
    table = json.loads((tmp_path / "res" / "toy_flows.json").read_text())["table"]
    assert {r["method"] for r in table} == set(methods) | {"ours", "dmd"}
    assert all(r["w2_fixed_x0"] > 0 and r["w1_fresh_noise"] > 0 for r in table)
    for r in table:  # the fresh-noise columns are the mean and spread of 2 draws
        assert len(r["w2_fresh_noise_draws"]) == 2
        assert r["w2_fresh_noise"] == pytest.approx(sum(r["w2_fresh_noise_draws"]) / 2)
        assert r["w2_fresh_noise_sd"] == pytest.approx(abs(np.diff(r["w2_fresh_noise_draws"])[0]) / 2**0.5)
    fm_1000 = next(r for r in table if r["method"] == "fm" and r["nfe"] == 1000)
    paired = {r["method"]: r for r in results["one_step_against_flow_matching"]}
    assert set(paired) == {r["method"] for r in table if r["nfe"] == 1} - {"fm"}
    ours = next(r for r in table if r["method"] == "ours")
    differences = np.subtract(ours["w2_fresh_noise_draws"], fm_1000["w2_fresh_noise_draws"])
    assert paired["ours"]["w2_difference"] == pytest.approx(differences.mean())
    assert paired["ours"]["draws_lower"] == int((differences < 0).sum())
    assert "| ours: OT generator (1 step) | 1 |" in (tmp_path / "res" / "toy_flows.md").read_text()
    assert results["floor"]["n"] == 500 and len(results["floor"]["w2_draws"]) == 2


def test_a_consistency_student_starts_as_its_velocity_teacher_for_every_jump():
    torch.manual_seed(0)
    teacher = MLP(1)
    student = with_interval_input(teacher)
    z, t = torch.randn(8, 2), torch.rand(8)
    for t_end in (t, torch.ones(8), (t + 1) / 2):
        torch.testing.assert_close(student(z, t, t_end), teacher(z, t), rtol=0, atol=1e-6)
