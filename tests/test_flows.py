import math
import subprocess
import sys

import ot
import pytest
import torch

from lerobot_flowpolicies.flows import (
    consistency_target,
    contraction,
    couple,
    ddpm_times,
    denoised,
    densest,
    distribution_matching_direction,
    distribution_matching_loss,
    euler,
    farthest,
    linear_path,
    meanflow_loss,
    meanflow_sample,
    meanflow_target,
    ot_pairing,
    per_sample_mean,
    pseudo_huber,
    sample_consistency_times,
    sample_meanflow_times,
    sample_midpoints,
    sample_shortcut_steps,
    sample_time,
    self_consistency_target,
    self_guidance_target,
    shortcut_target,
)


def test_linear_path_endpoints_and_velocity():
    x0, x1 = torch.randn(5, 3, 2), torch.randn(5, 3, 2)
    x_at_0, v = linear_path(x0, x1, torch.zeros(5))
    x_at_1, _ = linear_path(x0, x1, torch.ones(5))
    torch.testing.assert_close(x_at_0, x0)
    torch.testing.assert_close(x_at_1, x1)
    torch.testing.assert_close(v, x1 - x0)
    x_half, _ = linear_path(x0, x1, torch.full((5,), 0.5))
    torch.testing.assert_close(x_half, (x0 + x1) / 2)


def test_euler_one_step_is_x0_plus_v():
    x0 = torch.randn(7, 2)
    velocity = lambda x, t: torch.sin(x) + t[:, None]  # noqa: E731
    torch.testing.assert_close(euler(velocity, x0, 1), x0 + velocity(x0, torch.zeros(7)))


def test_euler_counts_calls_and_integrates_exactly_for_constant_velocity():
    calls = []

    def velocity(x, t):
        calls.append(float(t[0]))
        return torch.ones_like(x) * 2.0

    x0 = torch.zeros(3, 2)
    traj = euler(velocity, x0, 4, return_trajectory=True)
    assert calls == [0.0, 0.25, 0.5, 0.75]
    assert traj.shape == (5, 3, 2)
    torch.testing.assert_close(traj[-1], torch.full((3, 2), 2.0))


def test_euler_converges_on_a_linear_ode():
    # dx/dt = x  ->  x(1) = e * x(0); Euler's error shrinks like 1/K.
    x0 = torch.ones(1, 1, dtype=torch.float64)
    err = [abs(float(euler(lambda x, t: x, x0, k)) - math.e) for k in (10, 100, 1000)]
    assert err[0] > err[1] > err[2] and err[2] < 2e-3


def test_euler_from_a_later_time_steps_over_the_rest_of_the_interval():
    calls = []

    def velocity(x, t):
        calls.append(float(t[0]))
        return torch.ones_like(x) * 2.0

    x = euler(velocity, torch.zeros(3, 2), 2, t_start=0.5)
    assert calls == [0.5, 0.75]
    torch.testing.assert_close(x, torch.full((3, 2), 1.0))  # 2.0 over the half interval left


def test_euler_with_a_start_time_per_sample_steps_each_over_its_own_interval():
    calls = []

    def velocity(x, t):
        calls.append(t.tolist())
        return x + t[:, None]  # depends on both, so that a wrong time or step size shows

    x0 = torch.randn(2, 3)
    x = euler(velocity, x0, 2, t_start=torch.tensor([0.0, 0.5]))
    assert calls == [[0.0, 0.5], [0.5, 0.75]]
    for i, start in enumerate([0.0, 0.5]):
        torch.testing.assert_close(x[i : i + 1], euler(velocity, x0[i : i + 1], 2, t_start=start))
    with pytest.raises(ValueError, match="t_start"):
        euler(velocity, x0, 1, t_start=torch.tensor([0.0, 1.0]))


def test_samplers_reject_zero_steps_and_a_start_outside_the_interval():
    with pytest.raises(ValueError, match="num_steps"):
        euler(lambda x, t: x, torch.zeros(1, 2), 0)
    with pytest.raises(ValueError, match="t_start"):
        euler(lambda x, t: x, torch.zeros(1, 2), 1, t_start=1.0)


def test_meanflow_one_step_sample():
    x0 = torch.randn(4, 2)
    u = lambda z, t, e: z * 0 + (e - t)[:, None] * 3.0  # noqa: E731
    torch.testing.assert_close(meanflow_sample(u, x0, 1), x0 + 3.0)


def test_ot_pairing_is_a_permutation_that_lowers_cost():
    g = torch.Generator().manual_seed(0)
    x0, x1 = torch.randn(64, 2, generator=g), torch.randn(64, 2, generator=g) + 3
    j = ot_pairing(x0, x1)
    assert sorted(j.tolist()) == list(range(64))
    ot_cost = (x0 - x1[j]).pow(2).sum(1).mean()
    random_cost = (x0 - x1).pow(2).sum(1).mean()
    assert ot_cost < random_cost
    # equals POT's exact optimal cost
    exact = ot.emd2(
        torch.full((64,), 1 / 64, dtype=torch.float64),
        torch.full((64,), 1 / 64, dtype=torch.float64),
        ot.dist(x0.double(), x1.double()),
    )
    assert float(ot_cost) == pytest.approx(float(exact), rel=1e-5)


def test_couple_reorders_noise_only():
    x0, x1 = torch.randn(16, 4, 2), torch.randn(16, 4, 2)
    assert couple(x0, x1, "independent") is x0
    coupled = couple(x0, x1, "minibatch_ot")
    assert sorted(map(tuple, coupled.flatten(1).tolist())) == sorted(map(tuple, x0.flatten(1).tolist()))
    with pytest.raises(ValueError, match="Unknown coupling"):
        couple(x0, x1, "sinkhorn")


def test_time_samplers():
    t = sample_time(10_000, "uniform")
    assert float(t.min()) >= 0 and float(t.max()) <= 1 and abs(float(t.mean()) - 0.5) < 0.02
    t = sample_time(10_000, "logit_normal", logit_normal_mean=1.0)
    assert float(t.median()) == pytest.approx(1 / (1 + math.exp(-1.0)), abs=0.02)
    t, t_end = sample_meanflow_times(10_000, equal_fraction=0.75)
    assert bool((t <= t_end).all())
    assert float((t == t_end).float().mean()) == pytest.approx(0.75, abs=0.02)
    with pytest.raises(ValueError, match="Unknown time distribution"):
        sample_time(3, "beta")


def test_ddpm_times_are_its_noise_levels_on_the_linear_path_weighted_as_its_epsilon_loss():
    alphas_cumprod = torch.linspace(0.99, 0.01, 5, dtype=torch.float64)
    times, weights = ddpm_times(alphas_cumprod)
    assert bool((times.diff() < 0).all()) and float(weights.sum()) == pytest.approx(1.0)
    torch.manual_seed(0)
    x1, eps, v_hat = torch.randn(3, 5, 8, dtype=torch.float64)
    a, b = alphas_cumprod.sqrt()[:, None], (1 - alphas_cumprod).sqrt()[:, None]
    x_t, v = linear_path(eps, x1, times)
    torch.testing.assert_close(x_t, (a * x1 + b * eps) / (a + b))  # the same point as DDPM's, rescaled
    x1_hat = x_t + (1 - times[:, None]) * v_hat  # the data a velocity estimate implies, then DDPM's noise from it
    eps_hat = (a * x1 + b * eps - a * x1_hat) / b
    epsilon_loss, velocity_loss = ((eps_hat - eps) ** 2).sum(1), ((v_hat - v) ** 2).sum(1)
    torch.testing.assert_close(epsilon_loss, times**2 * velocity_loss)
    torch.testing.assert_close(weights, times**2 / (times**2).sum())
    drawn = sample_time(40_000, "ddpm", alphas_cumprod=alphas_cumprod, generator=torch.Generator().manual_seed(0))
    assert set(drawn.tolist()) <= set(times.tolist())
    frequencies = torch.stack([(drawn == t).double().mean() for t in times])
    torch.testing.assert_close(frequencies, weights, atol=0.01, rtol=0)
    with pytest.raises(ValueError, match="needs the DDPM schedule"):
        sample_time(3, "ddpm")


def _toy_average_velocity():
    net = torch.nn.Sequential(torch.nn.Linear(4, 32), torch.nn.Tanh(), torch.nn.Linear(32, 2)).double()
    return lambda z, t, e: net(torch.cat([z, t[:, None], e[:, None]], dim=1)), net


def test_meanflow_jvp_matches_finite_differences():
    u_fn, _ = _toy_average_velocity()
    g = torch.Generator().manual_seed(0)
    z, v = (
        torch.randn(8, 2, generator=g, dtype=torch.float64),
        torch.randn(8, 2, generator=g, dtype=torch.float64),
    )
    t, t_end = (
        torch.rand(8, generator=g, dtype=torch.float64) * 0.5,
        torch.full((8,), 0.9, dtype=torch.float64),
    )
    u, u_target = meanflow_target(u_fn, z, t, t_end, v)
    h = 1e-6  # d/dt u(z + h v, t + h, t_end), a central difference along the path
    du_dt = (u_fn(z + h * v, t + h, t_end) - u_fn(z - h * v, t - h, t_end)) / (2 * h)
    torch.testing.assert_close(u, u_fn(z, t, t_end))
    torch.testing.assert_close(u_target, v + (t_end - t)[:, None] * du_dt, atol=1e-7, rtol=1e-6)
    assert not u_target.requires_grad and u.requires_grad


def test_meanflow_target_on_a_mixed_batch_matches_a_full_batch_jvp():
    # Samples with t_end = t get v; the others a jvp on their own rows, with the condition sliced alike.
    net = torch.nn.Sequential(torch.nn.Linear(7, 32), torch.nn.Tanh(), torch.nn.Linear(32, 2)).double()
    u_fn = lambda z, t, e, c: net(torch.cat([z, t[:, None], e[:, None], c], dim=1))  # noqa: E731
    g = torch.Generator().manual_seed(1)
    z, v, cond = (torch.randn(6, n, generator=g, dtype=torch.float64) for n in (2, 2, 3))
    t = torch.tensor([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], dtype=torch.float64)
    t_end = torch.tensor([0.1, 0.9, 0.3, 0.8, 0.5, 1.0], dtype=torch.float64)
    u, u_target = meanflow_target(u_fn, z, t, t_end, v, condition=cond)
    full, du_dt = torch.func.jvp(
        lambda z_, t_, e_: u_fn(z_, t_, e_, cond), (z, t, t_end), (v, torch.ones_like(t), torch.zeros_like(t))
    )
    torch.testing.assert_close(u, full)
    torch.testing.assert_close(u_target, v + (t_end - t)[:, None] * du_dt)
    torch.testing.assert_close(u_target[::2], v[::2])
    assert u.requires_grad and not u_target.requires_grad


def test_meanflow_target_is_exact_for_a_true_average_velocity():
    # Straight paths with a constant velocity c: the average velocity over any interval is c,
    # so the MeanFlow identity gives u_target = v = c.
    c = torch.tensor([[1.0, -2.0]]).expand(5, 2)
    u_fn = lambda z, t, e: c + 0 * z  # noqa: E731
    u, u_target = meanflow_target(u_fn, torch.randn(5, 2), torch.rand(5), torch.ones(5), c.clone())
    torch.testing.assert_close(u_target, c)


def test_meanflow_loss_is_squared_error_and_masks():
    u, target = torch.zeros(2, 3, 1), torch.tensor([[[1.0], [1.0], [1.0]], [[2.0], [2.0], [4.0]]])
    assert float(meanflow_loss(u, target)) == pytest.approx((1 + 8) / 2)
    mask = torch.tensor([[[1.0], [1.0], [1.0]], [[1.0], [1.0], [0.0]]])
    assert float(meanflow_loss(u, target, mask=mask)) == pytest.approx((1 + 4) / 2)
    # adaptive weighting: each sample's loss becomes e / (e + eps)^1 ~ 1
    assert float(meanflow_loss(u, target, adaptive_weight_power=1.0)) == pytest.approx(1.0, abs=1e-3)


def exp_flow_average_velocity(z, t, t_end):
    """dz/dt = z: the exact average velocity z (e^h - 1) / h over h = t_end - t, and z itself at h = 0."""
    h = (t_end - t)[:, None]
    return torch.where(h > 0, z * torch.expm1(h) / h.clamp_min(1e-12), z)


def test_the_shortcut_target_of_a_true_average_velocity_is_itself():
    z = torch.randn(6, 3, dtype=torch.float64)
    t = torch.tensor([0.0, 0.5, 0.25, 0.0, 0.75, 0.5], dtype=torch.float64)
    d = torch.tensor([1.0, 0.5, 0.25, 0.5, 0.25, 0.125], dtype=torch.float64)
    target = shortcut_target(exp_flow_average_velocity, z, t, d, max_steps=128)
    torch.testing.assert_close(target, exp_flow_average_velocity(z, t, t + d))


def test_the_finest_shortcut_target_is_two_empty_steps():
    """Half steps of 1 / max_steps are told as empty: the target is the mean of two Euler velocities."""
    z, h = torch.randn(4, 3, dtype=torch.float64), 1 / 8
    t = torch.full((4,), 0.5, dtype=torch.float64)
    target = shortcut_target(exp_flow_average_velocity, z, t, torch.full((4,), 2 * h, dtype=torch.float64), 8)
    torch.testing.assert_close(target, (z + z * (1 + h)) / 2)


def test_shortcut_steps_cover_every_level_on_its_grid():
    t, d = sample_shortcut_steps(7 * 300, max_steps=128, generator=torch.Generator().manual_seed(0))
    assert sorted(set(d.tolist())) == [2.0**-k for k in range(6, -1, -1)]
    assert torch.equal(t, torch.floor(t / d) * d) and bool((t + d <= 1).all())
    assert set(t[d == 0.5].tolist()) == {0.0, 0.5}
    small = torch.cat([sample_shortcut_steps(2, max_steps=128)[1] for _ in range(60)])
    assert len(set(small.tolist())) == 7  # batches smaller than the levels still train every level in turn
    with pytest.raises(ValueError, match="power of two"):
        sample_shortcut_steps(4, max_steps=100)


def test_the_flow_math_imports_and_runs_without_lerobot():
    """`flows` is free of LeRobot: it imports, and integrates, in a Python where `import lerobot` fails."""
    code = (
        "import sys; sys.modules['lerobot'] = None; "  # any import of lerobot now raises ImportError
        "import torch, lerobot_flowpolicies.flows as f; "
        "print(f.euler(lambda x, t: torch.ones_like(x), torch.zeros(2, 3), 4).sum().item())"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "6.0"


def point_mass_velocity(c: torch.Tensor):
    """The exact velocity field of the straight path to the point mass `c` (B, ...): (c - x_t) / (1 - t)."""
    return lambda x_t, t: (c - x_t) / (1 - t).reshape(-1, *[1] * (x_t.ndim - 1))


def test_the_denoiser_of_a_point_mass_velocity_is_the_point():
    c, x_t, t = torch.randn(6, 4, 2), torch.randn(6, 4, 2), torch.rand(6) * 0.9
    torch.testing.assert_close(denoised(x_t, t, point_mass_velocity(c)(x_t, t)), c)


def test_distribution_matching_moves_the_samples_to_the_teachers_mode_and_stops_there():
    """Teacher: a point mass at c. Fake: the point mass of the generator's own samples x. The normalised KL
    gradient is (x - c) / mean|x - c|; a step against it moves x towards c, and it is zero where fake = real."""
    x, c, t, noise = torch.randn(8, 4, 2), torch.randn(8, 4, 2), torch.rand(8) * 0.9, torch.randn(8, 4, 2)
    direction = distribution_matching_direction(x, point_mass_velocity(c), point_mass_velocity(x), t, noise)
    scale = (x - c).abs().mean(dim=(1, 2), keepdim=True)
    torch.testing.assert_close(direction, (x - c) / scale)
    assert ((x - 0.1 * direction - c).norm() < (x - c).norm()).item()
    same = distribution_matching_direction(x, point_mass_velocity(c), point_mass_velocity(c), t, noise)
    assert torch.equal(same, torch.zeros_like(x))


def test_the_distribution_matching_loss_has_the_direction_as_its_gradient():
    x, direction = torch.randn(5, 3, 2, requires_grad=True), torch.randn(5, 3, 2)
    distribution_matching_loss(x, direction).backward()
    torch.testing.assert_close(x.grad, direction / x.numel())


def test_the_consistency_target_is_the_teachers_step_then_the_students_jump():
    """A teacher v(z, s) = a (1 + s) and a student of constant jump b: the target is their time-weighted mean, the
    teacher read at t and the student from u = min(t + step, t_end) to t_end; the teacher's velocity alone where
    the jump is no longer than its step. No gradient reaches the target."""
    z = torch.randn(4, 3, dtype=torch.float64)
    t = torch.tensor([0.0, 0.2, 0.5, 0.7], dtype=torch.float64)
    t_end = torch.tensor([1.0, 0.6, 0.55, 0.7], dtype=torch.float64)
    a, b = 2.0, torch.tensor(-1.0, dtype=torch.float64, requires_grad=True)
    calls = []
    target = consistency_target(
        lambda z_, s: a * (1 + s)[:, None].expand_as(z_),
        lambda z_, s, s_end: calls.append((z_, s, s_end)) or b * torch.ones_like(z_),
        z,
        t,
        t_end,
        teacher_step=0.1,
    )
    v = a * (1 + t)
    expected = torch.stack([(0.1 * v[0] + 0.9 * b) / 1.0, (0.1 * v[1] + 0.3 * b) / 0.4, v[2], v[3]]).detach()
    torch.testing.assert_close(target, expected[:, None].expand(4, 3))
    assert not target.requires_grad
    z_u, u, u_end = calls[0]
    torch.testing.assert_close(u, torch.tensor([0.1, 0.3, 0.55, 0.7], dtype=torch.float64))
    torch.testing.assert_close(u_end, t_end)
    torch.testing.assert_close(z_u, z + ((u - t) * v)[:, None])  # the student jumps on from the teacher's step


def test_pseudo_huber_is_near_the_rms_error_above_c_and_half_the_squared_error_over_2c_below():
    m = torch.tensor([9.0, 0.5, 1e-6], dtype=torch.float64)
    out = pseudo_huber(m, 1e-4)
    torch.testing.assert_close(out[:2], m[:2].sqrt(), atol=1e-3, rtol=0)
    assert float(pseudo_huber(m[2:], 1.0)) == pytest.approx(1e-6 / 2, rel=1e-3)


def test_per_sample_mean_leaves_out_masked_elements():
    values = torch.tensor([[[3.0], [3.0]], [[1.0], [5.0]]])
    torch.testing.assert_close(per_sample_mean(values), torch.tensor([3.0, 3.0]))
    mask = torch.tensor([[[1.0], [1.0]], [[1.0], [0.0]]])
    torch.testing.assert_close(per_sample_mean(values, mask), torch.tensor([3.0, 1.0]))


def test_consistency_times_end_after_they_start():
    t, t_end = sample_consistency_times(10_000, generator=torch.Generator().manual_seed(0))
    assert bool(((t >= 0) & (t <= t_end) & (t_end <= 1)).all())
    assert float(t.mean()) == pytest.approx(0.5, abs=0.02) and float(t_end.mean()) == pytest.approx(0.75, abs=0.02)


def point_mass_average_velocity(c: torch.Tensor):
    """The exact average velocity of the straight flow to the point mass `c` (B, ...): (c - z_t) / (1 - t)."""
    return lambda z, t, t_end: (c - z) / (1 - t).reshape(-1, *[1] * (z.ndim - 1))


def test_the_self_consistency_target_of_a_true_average_velocity_is_itself_from_any_midpoint():
    """Towards a point mass the jump from a later point m of the pair's path lands where the jump from t does; an
    empty interval gives x1 - x0. No gradient reaches the target."""
    x0, c = torch.randn(5, 4, 2, dtype=torch.float64), torch.randn(5, 4, 2, dtype=torch.float64)
    t = torch.tensor([0.0, 0.2, 0.5, 0.1, 0.6], dtype=torch.float64)
    t_end = torch.tensor([1.0, 0.9, 0.5, 0.4, 0.8], dtype=torch.float64)
    m = torch.tensor([0.3, 0.2, 0.5, 0.35, 0.8], dtype=torch.float64)
    weight = torch.tensor(1.0, dtype=torch.float64, requires_grad=True)
    u = point_mass_average_velocity(c)
    target = self_consistency_target(lambda z, s, e: weight * u(z, s, e), x0, c, t, m, t_end)
    torch.testing.assert_close(target, c - x0)
    assert not target.requires_grad
    wrong = self_consistency_target(lambda z, s, e: torch.zeros_like(z), x0, c, t, m, t_end)
    z_t, z_m = linear_path(x0, c, t)[0], linear_path(x0, c, m)[0]
    expected = (z_m - z_t) / (t_end - t).clamp_min(1e-12)[:, None, None]
    torch.testing.assert_close(wrong[[0, 1, 3, 4]], expected[[0, 1, 3, 4]])  # lands at z_m: the jump is its share
    torch.testing.assert_close(wrong[2], (c - x0)[2])


def test_the_contraction_falls_linearly_to_zero_and_stays_there():
    assert [contraction(step, 4) for step in (0, 1, 2, 4, 9)] == [1.0, 0.75, 0.5, 0.0, 0.0]


def test_midpoints_lie_in_the_contracted_range():
    g = torch.Generator().manual_seed(0)
    t, t_end = torch.rand(10_000, generator=g) / 2, 0.5 + torch.rand(10_000, generator=g) / 2
    for rho in (1.0, 0.25):
        m = sample_midpoints(t, t_end, rho, generator=g)
        assert bool(((m >= t) & (m <= t + rho * (t_end - t))).all())
        assert float(((m - t) / (t_end - t)).mean()) == pytest.approx(rho / 2, abs=0.01)
    assert torch.equal(sample_midpoints(t, t_end, 0.0), t)


@pytest.mark.parametrize("units", ["denoised", "velocity"])
def test_the_self_guidance_target_is_the_jump_plus_the_scaled_guidance_at_the_renoised_landing(units):
    z, jump, noise = torch.randn(3, 4, 2), torch.randn(3, 4, 2, requires_grad=True), torch.randn(3, 4, 2)
    t, t_renoise = torch.tensor([0.0, 0.3, 0.9]), torch.tensor([0.5, 0.1, 0.99])
    seen = []
    guidance = lambda z_, s: seen.append((z_, s)) or z_ * 2  # noqa: E731
    target = self_guidance_target(guidance, z, t, jump, noise, t_renoise, 0.5, units)
    ((renoised, s),) = seen
    landing = z + (1 - t)[:, None, None] * jump
    torch.testing.assert_close(renoised, (1 - t_renoise)[:, None, None] * noise + t_renoise[:, None, None] * landing)
    assert torch.equal(s, t_renoise)
    per_unit = (1 - t_renoise)[:, None, None] if units == "denoised" else 1  # x + (1 - t) v's difference, or v's
    torch.testing.assert_close(target, jump + 0.5 * per_unit * 2 * renoised)
    assert not target.requires_grad
    with pytest.raises(ValueError, match="Unknown guidance units 'score'"):
        self_guidance_target(guidance, z, t, jump, noise, t_renoise, 0.5, "score")


def test_densest_keeps_a_candidate_of_the_largest_cluster_not_one_between_modes_nor_a_lone_one():
    """Per element: 5 candidates near +1, 3 near -1 and one at 0 (the mean of all nine is near it) or one far off."""
    torch.manual_seed(0)
    big, small = 1 + 0.01 * torch.randn(2, 5, 3), -1 + 0.01 * torch.randn(2, 3, 3)
    between = torch.cat([torch.zeros(1, 1, 3), torch.full((1, 1, 3), 9.0)])
    candidates = torch.cat([between, small, big], dim=1)  # (2, 9, 3): the odd one first, the big cluster last
    for k in (1, 2, 4):
        chosen = densest(candidates, neighbours=k)
        assert chosen.shape == (2, 3)
        assert ((chosen - 1).abs() < 0.1).all(), k
    # ties go to the first candidate; k must leave a candidate out
    tie = torch.tensor([[[0.0], [0.0], [5.0], [5.0]]])
    assert densest(tie, neighbours=1).item() == 0.0
    with pytest.raises(ValueError, match=r"neighbours must be in \[1, 3\]"):
        densest(tie, neighbours=4)


def test_farthest_keeps_the_candidate_whose_chosen_steps_travel_farthest():
    """Three chunks of 4 steps: only steps 1 to 2 count, where the second travels 3 and the others 1 and 0."""
    steps = torch.tensor([[0.0, 0.0, 1.0, 9.0], [0.0, 0.0, 3.0, 0.0], [5.0, 2.0, 2.0, 2.0]])
    candidates = torch.stack([steps, torch.zeros_like(steps)], dim=-1)[None]  # (1, 3, 4, 2)
    torch.testing.assert_close(farthest(candidates, start=1, stop=3), candidates[0, 1][None])
    torch.testing.assert_close(farthest(candidates, start=0, stop=4), candidates[0, 0][None])  # 9 against 0, 3
