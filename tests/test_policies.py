import json
import shutil
from pathlib import Path

import pytest
import torch
from learned_checks import CHECKS
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot.policies.factory import get_policy_class
from policy_helpers import (
    FORK_FRAMES,
    HORIZON,
    N_OBS,
    fork_batch,
    sample_chunks,
    tiny_config,
    tiny_policy,
    train,
    trainable_policy,
)

from lerobot_flowpolicies.common.chained_sampling import correlated_noise, shifted_chunk
from lerobot_flowpolicies.common.configuration_unet_policy import PolicyConfigError
from lerobot_flowpolicies.common.model_card import make_model_card
from lerobot_flowpolicies.common.modeling_unet_policy import UnetChunkPolicy
from lerobot_flowpolicies.common.reflow_pairs import save_reflow_pairs
from lerobot_flowpolicies.flows import ddpm_times, densest, euler, farthest
from lerobot_flowpolicies.registry import POLICY_TYPES


@pytest.mark.parametrize("check", ["fork_flow_unet", "fork_meanflow_unet", "fork_shortcut_unet"])
def test_generative_policies_sample_both_branches_of_a_fork(check):
    """Nearly every sample lies near one of the two demonstrated chunks, and both are sampled."""
    values, policy = CHECKS[check].run()
    CHECKS[check].assert_bounds(values)
    assert policy.nfe_per_chunk == policy.config.num_inference_steps


def test_regression_predicts_the_average_of_the_fork():
    """Near the average of the two demonstrated chunks (zero), and far from both."""
    values, policy = CHECKS["fork_regression_unet"].run()
    CHECKS["fork_regression_unet"].assert_bounds(values)
    assert policy.nfe_per_chunk == 1


@pytest.mark.parametrize("policy_type", POLICY_TYPES)
def test_save_and_load_give_identical_actions(policy_type, tmp_path):
    policy = trainable_policy(policy_type, tmp_path)
    train(policy, 3)
    policy.save_pretrained(tmp_path / "policy")
    assert {"config.json", "model.safetensors"} <= {p.name for p in (tmp_path / "policy").iterdir()}
    loaded = get_policy_class(policy_type).from_pretrained(tmp_path / "policy")
    assert loaded.config.type == policy_type
    torch.testing.assert_close(sample_chunks(loaded, 4), sample_chunks(policy, 4), rtol=0, atol=0)
    # the LeRobot rollout path: queues, chunking, n_action_steps
    for p in (policy, loaded):
        p.reset()
    obs = {k: v[:1, -1] for k, v in fork_batch(1).items() if k.startswith("observation")}
    noise = torch.randn(1, 8, 2)
    assert torch.equal(policy.select_action(dict(obs), noise=noise), loaded.select_action(dict(obs), noise=noise))
    assert len(policy._queues["action"]) == policy.config.n_action_steps - 1


def test_loading_checks_type_and_completeness(tmp_path):
    tiny_policy("flow_unet").save_pretrained(tmp_path / "flow")
    with pytest.raises(TypeError, match="holds a 'flow_unet' policy, not a 'meanflow_unet'"):
        get_policy_class("meanflow_unet").from_pretrained(tmp_path / "flow")
    (tmp_path / "flow" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="missing model.safetensors"):
        get_policy_class("flow_unet").from_pretrained(tmp_path / "flow")


@pytest.mark.parametrize("policy_type", ["consistency_unet", "ofp_unet"])
def test_a_policy_told_where_its_step_ends_makes_one_unet_call_per_jump(policy_type, tmp_path):
    policy = trainable_policy(policy_type, tmp_path)
    train(policy, 2, lr=1e-3)
    sample_chunks(policy, 4)
    assert policy.nfe_per_chunk == 1
    policy.config.num_inference_steps = 2
    sample_chunks(policy, 4)
    assert policy.nfe_per_chunk == 2


def test_num_inference_steps_is_the_nfe_and_k1_is_one_euler_step():
    policy = tiny_policy("flow_unet", num_inference_steps=5)
    train(policy, 2)
    batch = fork_batch(3)
    noise = torch.randn(3, 8, 2)
    global_cond = policy.diffusion.encode_observations(batch)
    policy.diffusion.generate_actions(batch, noise=noise)
    assert policy.nfe_per_chunk == 5
    policy.config.num_inference_steps = 1  # what --policy.num_inference_steps=1 sets at eval time
    with torch.no_grad():
        one_step = policy.diffusion.conditional_sample(3, global_cond=global_cond, noise=noise)
        v0 = policy.diffusion.velocity(noise, torch.zeros(3), global_cond)
        torch.testing.assert_close(one_step, noise + v0)
        torch.testing.assert_close(one_step, euler(lambda x, t: policy.diffusion.velocity(x, t, global_cond), noise, 1))


@pytest.mark.parametrize("policy_type", ["flow_unet", "meanflow_unet", "shortcut_unet"])
def test_the_sampling_temperature_scales_the_prior_noise(policy_type):
    policy = tiny_policy(policy_type, num_inference_steps=1)
    batch = fork_batch(4)
    with torch.no_grad():
        cond = policy.diffusion.encode_observations(batch)
        torch.manual_seed(7)
        unit = policy.diffusion.prior_noise(4)  # the default temperature, 1
        policy.config.sampling_temperature = 0.5
        torch.manual_seed(7)
        warm = policy.diffusion.conditional_sample(4, global_cond=cond)
        torch.testing.assert_close(warm, policy.diffusion.conditional_sample(4, global_cond=cond, noise=0.5 * unit))
        policy.config.sampling_temperature = 0.0  # deterministic: every chunk starts from zeros
        zero = torch.zeros(4, HORIZON, 2)
        cold = policy.diffusion.conditional_sample(4, global_cond=cond)
        torch.testing.assert_close(cold, policy.diffusion.conditional_sample(4, global_cond=cond, noise=zero))
    with pytest.raises(PolicyConfigError, match="sampling_temperature must be >= 0"):
        tiny_config(policy_type, sampling_temperature=-1.0)


def jump(model, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
    """The velocity of a one-step sampler's step from time t (B,) to 1: a flow's Euler step, or an average-velocity
    network's jump."""
    if hasattr(model, "velocity"):
        return model.velocity(x, t, cond)
    return model.average_velocity(x, t, torch.ones_like(t), cond)


@pytest.mark.parametrize("policy_type", ["flow_unet", "consistency_unet", "ofp_unet"])
def test_chained_sampling_starts_each_chunk_of_an_episode_after_the_first_from_the_previous_one(policy_type):
    policy = tiny_policy(policy_type, num_inference_steps=1, chain_time=0.25)
    model, steps = policy.diffusion, policy.config.n_action_steps  # 4 of the horizon's 8
    chunk = torch.arange(HORIZON, dtype=torch.float32)[None, :, None].expand(2, -1, 2)
    torch.testing.assert_close(shifted_chunk(chunk, steps)[0, :, 0], torch.tensor([4.0, 5, 6, 7, 7, 7, 7, 7]))
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    noise = [torch.randn(2, HORIZON, 2) for _ in range(3)]
    with torch.no_grad():
        cond = model.encode_observations({key: value[:, None].expand(-1, N_OBS, -1) for key, value in obs.items()})
        first = noise[0] + jump(model, noise[0], torch.zeros(2), cond)  # an episode's first chunk: from t = 0
        x_t0 = 0.75 * noise[1] + 0.25 * shifted_chunk(first, steps)
        second = x_t0 + 0.75 * jump(model, x_t0, torch.full((2,), 0.25), cond)
        executed = [policy.select_action(dict(obs), noise=noise[i // steps]) for i in range(2 * steps)]
        torch.testing.assert_close(executed[0], first[:, N_OBS - 1])
        torch.testing.assert_close(executed[steps], second[:, N_OBS - 1])  # the next chunk, chained
        # a chunk asked for directly is not chained, and a new episode starts from t = 0 again
        direct = model.conditional_sample(2, global_cond=cond, noise=noise[2])
        torch.testing.assert_close(direct, noise[2] + jump(model, noise[2], torch.zeros(2), cond))
        policy.reset()
        assert model.previous_chunk is None
        torch.testing.assert_close(policy.select_action(dict(obs), noise=noise[2]), direct[:, N_OBS - 1])
        dmd = tiny_policy("dmd_unet")  # its generator is trained at t = 0 alone: never chained
        dmd.select_action(dict(obs))
        assert dmd.diffusion.previous_chunk is None


def stall_episode(policy, noise: list[torch.Tensor]) -> tuple:
    """Two envs, neither moving for the first chunk (drawn from noise[0]), then env 1 moved: (the first chunk,
    the second chunk's first executed action, drawn from noise[1] after torch.manual_seed(5), the two chunks'
    conditions, the moved observation)."""
    model, steps = policy.diffusion, policy.config.n_action_steps
    still = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    moved = still | {"observation.state": still["observation.state"] + torch.tensor([[0.0], [1.0]])}  # env 1 only
    cond = [
        model.encode_observations({key: torch.stack([a[key], b[key]], dim=1) for key in still})
        for a, b in [(still, still), (still, moved)]
    ]
    first = noise[0] + jump(model, noise[0], torch.zeros(2), cond[0])
    for _ in range(steps):
        policy.select_action(dict(still), noise=noise[0])
    torch.manual_seed(5)
    return first, policy.select_action(dict(moved), noise=noise[1]), cond, moved


@pytest.mark.parametrize("policy_type", ["flow_unet", "consistency_unet", "ofp_unet"])
def test_a_chunk_after_a_stall_is_drawn_afresh_and_the_others_stay_chained(policy_type):
    """stall_distance: an env whose robot state moved less than it since the previous chunk draws the next from
    fresh N(0, I) at t = 0 (not from the temperature-0.5 noise given); one that moved stays chained."""
    policy = tiny_policy(policy_type, num_inference_steps=1, chain_time=0.25, stall_distance=0.5)
    policy.config.sampling_temperature = 0.5
    model, steps = policy.diffusion, policy.config.n_action_steps
    noise = [0.5 * torch.randn(2, HORIZON, 2) for _ in range(2)]
    with torch.no_grad():
        first, second, cond, moved = stall_episode(policy, noise)
        torch.manual_seed(5)
        fresh = torch.randn(2, HORIZON, 2)
        start = torch.stack([fresh[0], 0.75 * noise[1][1] + 0.25 * shifted_chunk(first, steps)[1]])
        t0 = torch.tensor([0.0, 0.25])
        expected = start + (1 - t0)[:, None, None] * jump(model, start, t0, cond[1])
        torch.testing.assert_close(second, expected[:, N_OBS - 1])
        for _ in range(steps - 1):
            policy.select_action(dict(moved), noise=noise[1])
        torch.manual_seed(6)  # the next chunk: neither env moved since the last, both restart
        third = policy.select_action(dict(moved), noise=noise[1])
        torch.manual_seed(6)
        fresh = torch.randn(2, HORIZON, 2)
        cond = model.encode_observations({key: moved[key][:, None].expand(-1, N_OBS, -1) for key in moved})
        torch.testing.assert_close(third, (fresh + jump(model, fresh, torch.zeros(2), cond))[:, N_OBS - 1])
        # a chunk asked for directly never restarts
        direct = model.conditional_sample(2, global_cond=cond, noise=noise[1])
        torch.testing.assert_close(direct, noise[1] + jump(model, noise[1], torch.zeros(2), cond))
        policy.reset()
        assert model.previous_state is None and model.previous_chunk is None


def test_correlated_noise_keeps_the_shared_times_noise_and_its_law():
    previous, fresh = torch.randn(2, 20_000, HORIZON, 1).unbind(0)
    same = correlated_noise(previous, fresh, 1.0, 4)
    torch.testing.assert_close(same, torch.cat([previous[:, 4:], fresh[:, 4:]], dim=1))
    mixed = correlated_noise(previous, fresh, 0.6, 4)
    torch.testing.assert_close(mixed[:, :4], 0.6 * previous[:, 4:] + 0.8 * fresh[:, :4])
    assert torch.equal(correlated_noise(previous, fresh, 0.0, 4), fresh)
    std = mixed.std(dim=0).flatten()  # each time's noise still N(0, 1): 20,000 draws, std's sd about 0.005
    assert (std - 1).abs().max() < 0.03
    shared_corr = (mixed[:, :4] * previous[:, 4:]).mean(dim=0)
    assert (shared_corr - 0.6).abs().max() < 0.04


@pytest.mark.parametrize("policy_type", ["flow_unet", "consistency_unet", "ofp_unet"])
def test_correlated_noise_starts_each_chunk_of_an_episode_after_the_first_from_the_previous_chunks_noise(
    policy_type,
):
    """noise_correlation 0.6, chained: the second chunk's prior noise is correlated_noise(first's, the noise given)
    and its start mixes that with the previous chunk; a direct call and a new episode take the noise as given."""
    policy = tiny_policy(policy_type, num_inference_steps=1, chain_time=0.25, noise_correlation=0.6)
    model, steps = policy.diffusion, policy.config.n_action_steps
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    noise = [torch.randn(2, HORIZON, 2) for _ in range(3)]
    with torch.no_grad():
        cond = model.encode_observations({key: value[:, None].expand(-1, N_OBS, -1) for key, value in obs.items()})
        first = noise[0] + jump(model, noise[0], torch.zeros(2), cond)
        prior = correlated_noise(noise[0], noise[1], 0.6, steps)
        x_t0 = 0.75 * prior + 0.25 * shifted_chunk(first, steps)
        second = x_t0 + 0.75 * jump(model, x_t0, torch.full((2,), 0.25), cond)
        executed = [policy.select_action(dict(obs), noise=noise[i // steps]) for i in range(2 * steps)]
        torch.testing.assert_close(executed[0], first[:, N_OBS - 1])
        torch.testing.assert_close(executed[steps], second[:, N_OBS - 1])
        torch.testing.assert_close(model.previous_noise, prior)
        direct = model.conditional_sample(2, global_cond=cond, noise=noise[2])
        torch.testing.assert_close(direct, noise[2] + jump(model, noise[2], torch.zeros(2), cond))
        policy.reset()
        assert model.previous_noise is None
        torch.testing.assert_close(policy.select_action(dict(obs), noise=noise[2]), direct[:, N_OBS - 1])


def test_correlated_noise_works_without_chaining_and_one_keeps_every_times_draw():
    """Unchained, rho = 1: the second chunk maps the first's noise on the shared times and the noise given after."""
    policy = tiny_policy("flow_unet", num_inference_steps=1, noise_correlation=1.0)
    model, steps = policy.diffusion, policy.config.n_action_steps
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    noise = [torch.randn(2, HORIZON, 2) for _ in range(2)]
    with torch.no_grad():
        executed = [policy.select_action(dict(obs), noise=noise[i // steps]) for i in range(2 * steps)]
        cond = model.encode_observations({key: value[:, None].expand(-1, N_OBS, -1) for key, value in obs.items()})
        prior = torch.cat([noise[0][:, steps:], noise[1][:, steps:]], dim=1)
        expected = prior + model.velocity(prior, torch.zeros(2), cond)
    torch.testing.assert_close(executed[steps], expected[:, N_OBS - 1])


@pytest.mark.parametrize("policy_type", ["flow_unet", "consistency_unet", "ofp_unet"])
def test_candidates_are_drawn_as_one_batch_and_the_densest_is_kept_and_chained(policy_type):
    """num_candidates 4, chained: a chunk is the densest of 4 one-call samples from the 4 noise rows of its
    element, drawn with one network call; the next chunk's 4 candidates start from the chunk kept."""
    policy = tiny_policy(policy_type, num_inference_steps=1, chain_time=0.25, num_candidates=4)
    model, steps = policy.diffusion, policy.config.n_action_steps
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    noise = [torch.randn(8, HORIZON, 2) for _ in range(2)]
    with torch.no_grad():
        cond = model.encode_observations({key: value[:, None].expand(-1, N_OBS, -1) for key, value in obs.items()})
        rows = cond.repeat_interleave(4, 0)
        candidates = noise[0] + jump(model, noise[0], torch.zeros(8), rows)
        first = densest(candidates.unflatten(0, (2, 4)), neighbours=1)
        x_t0 = 0.75 * noise[1] + 0.25 * shifted_chunk(first, steps).repeat_interleave(4, 0)
        second = densest((x_t0 + 0.75 * jump(model, x_t0, torch.full((8,), 0.25), rows)).unflatten(0, (2, 4)), 1)
        executed = [policy.select_action(dict(obs), noise=noise[i // steps]) for i in range(2 * steps)]
        assert policy.nfe_per_chunk == 1
        torch.testing.assert_close(executed[0], first[:, N_OBS - 1])
        torch.testing.assert_close(executed[steps], second[:, N_OBS - 1])
        # a direct call keeps the densest too, and noise for one candidate per element is refused
        direct = model.conditional_sample(2, global_cond=cond, noise=noise[0])
        torch.testing.assert_close(direct, first)
        with pytest.raises(ValueError, match="2 chunks of 4 candidates take 8"):
            model.conditional_sample(2, global_cond=cond, noise=noise[0][:2])


@pytest.mark.parametrize("policy_type", ["flow_unet", "consistency_unet", "ofp_unet"])
def test_after_a_stall_the_farthest_travelling_of_its_candidates_is_kept_in_the_same_call(policy_type):
    """stall_candidates 3: the env that did not move draws its chunk as the farthest-travelling of 3 from fresh
    N(0, I) at t = 0; the one that moved stays chained; one network call for both."""
    policy = tiny_policy(policy_type, num_inference_steps=1, chain_time=0.25, stall_distance=0.5, stall_candidates=3)
    model, steps = policy.diffusion, policy.config.n_action_steps
    noise = [torch.randn(2, HORIZON, 2) for _ in range(2)]
    with torch.no_grad():
        first, second, cond, _ = stall_episode(policy, noise)
        assert policy.nfe_per_chunk == 1
        torch.manual_seed(5)
        fresh, extra = torch.randn(2, HORIZON, 2), torch.randn(2, HORIZON, 2)
        own = torch.stack([fresh[0], extra[0], extra[1]])
        candidates = own + jump(model, own, torch.zeros(3), cond[1][:1].expand(3, -1))
        stalled = farthest(candidates[None], N_OBS - 1, N_OBS - 1 + steps)[0]
        start = 0.75 * noise[1][1] + 0.25 * shifted_chunk(first, steps)[1]
        chained = start + 0.75 * jump(model, start[None], torch.full((1,), 0.25), cond[1][1:])[0]
        torch.testing.assert_close(second, torch.stack([stalled, chained])[:, N_OBS - 1])


def test_the_stall_restart_works_without_chaining_too():
    """Unchained (chain_time 0), a chunk after a stall is drawn from fresh N(0, I), not from the noise given."""
    policy = tiny_policy("flow_unet", num_inference_steps=1, stall_distance=0.5)
    steps = policy.config.n_action_steps
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    noise = torch.zeros(2, HORIZON, 2)
    with torch.no_grad():
        first = [policy.select_action(dict(obs), noise=noise) for _ in range(steps)][0]
        torch.manual_seed(3)
        second = policy.select_action(dict(obs), noise=noise)
        torch.manual_seed(3)
        fresh = torch.randn(2, HORIZON, 2)
        cond = policy.diffusion.encode_observations({k: v[:, None].expand(-1, N_OBS, -1) for k, v in obs.items()})
        expected = fresh + policy.diffusion.velocity(fresh, torch.zeros(2), cond)
    torch.testing.assert_close(second, expected[:, N_OBS - 1])
    assert not torch.equal(second, first)


def test_meanflow_identity_holds_for_an_analytic_flow():
    """dz/dt = z: z_t = z_0 e^t, average velocity u(z, t, t_end) = z (e^h - 1) / h with h = t_end - t."""
    from lerobot_flowpolicies.flows import meanflow_target

    def u_fn(z, t, t_end):
        h = (t_end - t)[:, None]
        return z * torch.expm1(h) / h

    z = torch.randn(6, 3, dtype=torch.float64)
    t = torch.linspace(0.0, 0.5, 6, dtype=torch.float64)
    t_end = torch.full((6,), 0.9, dtype=torch.float64)
    u, u_target = meanflow_target(u_fn, z, t, t_end, v=z)
    torch.testing.assert_close(u_target, u)


def test_a_shortcut_policy_samples_its_trained_step_sizes_with_one_call_each():
    policy = tiny_policy("shortcut_unet", num_inference_steps=4)
    batch = fork_batch(3)
    noise = torch.randn(3, HORIZON, 2)
    with torch.no_grad():
        cond = policy.diffusion.encode_observations(batch)
        x = noise
        for i in range(4):
            t = torch.full((3,), i / 4)
            x = x + policy.diffusion.average_velocity(x, t, t + 0.25, cond) / 4
        torch.testing.assert_close(policy.diffusion.conditional_sample(3, global_cond=cond, noise=noise), x)
    policy.diffusion.generate_actions(batch, noise=noise)
    assert policy.nfe_per_chunk == 4


def test_the_shortcut_loss_is_flow_matching_plus_two_half_steps_on_a_share_of_the_batch():
    policy = tiny_policy("shortcut_unet", max_steps=8, bootstrap_fraction=0.25)
    model, batch, n = policy.diffusion, fork_batch(8), 2
    calls, network = [], model.average_velocity

    def recorded(z, t, t_end, cond):
        out = network(z, t, t_end, cond)
        calls.append({"z": z, "t": t, "t_end": t_end, "out": out.detach(), "grad": torch.is_grad_enabled()})
        return out

    model.average_velocity = recorded
    torch.manual_seed(3)
    model.compute_loss(batch).backward()
    grads = [p.grad.clone() for p in policy.parameters()]
    first, second, last = calls
    assert not first["grad"] and not second["grad"] and last["grad"]
    t, t_end = last["t"], last["t_end"]
    d = t_end[:n] - t[:n]
    assert set(d.tolist()) <= {1.0, 0.5, 0.25} and torch.equal(t_end[n:], t[n:])  # flow rows: the empty step
    torch.testing.assert_close(second["t"], t[:n] + d / 2)
    x1 = batch["action"]
    x0 = (last["z"] - t[:, None, None] * x1) / (1 - t[:, None, None])
    target = torch.cat([(first["out"] + second["out"]) / 2, (x1 - x0)[n:]])
    policy.zero_grad()
    prediction = network(last["z"], t, t_end, model.encode_observations(batch))
    (prediction - target).pow(2).mean().backward()
    for ours, expected in zip(grads, [p.grad for p in policy.parameters()], strict=True):
        torch.testing.assert_close(ours, expected, rtol=1e-4, atol=1e-6)


def test_meanflow_jvp_through_the_unet_matches_finite_differences():
    policy = tiny_policy("meanflow_unet").double()
    model = policy.diffusion
    batch = {k: v.double() if v.is_floating_point() else v for k, v in fork_batch(4).items()}
    global_cond = model.encode_observations(batch)
    g = torch.Generator().manual_seed(0)
    z, v = (
        torch.randn(4, 8, 2, generator=g, dtype=torch.float64),
        torch.randn(4, 8, 2, generator=g, dtype=torch.float64),
    )
    t, t_end = (
        torch.tensor([0.1, 0.3, 0.5, 0.2], dtype=torch.float64),
        torch.tensor([0.4, 0.9, 0.5, 1.0], dtype=torch.float64),
    )
    u_fn = lambda z_, t_, e_: model.average_velocity(z_, t_, e_, global_cond)  # noqa: E731
    _, du_dt = torch.func.jvp(u_fn, (z, t, t_end), (v, torch.ones_like(t), torch.zeros_like(t_end)))
    h = 1e-5
    fd = (u_fn(z + h * v, t + h, t_end) - u_fn(z - h * v, t - h, t_end)) / (2 * h)
    torch.testing.assert_close(du_dt, fd, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "policy_type,overrides,message",
    [
        ("flow_unet", {"coupling": "sinkhorn"}, "Unknown coupling"),
        ("flow_unet", {"num_inference_steps": 0}, "num_inference_steps must be >= 1"),
        ("meanflow_unet", {"num_inference_steps": 0}, "num_inference_steps must be >= 1"),
        ("flow_unet", {"time_distribution": "beta"}, "Unknown time_distribution"),
        ("shortcut_unet", {"logit_normal_std": 0.0}, "logit_normal_std must be > 0"),
        ("regression_unet", {"horizon": 10}, "horizon should be an integer multiple"),
        ("meanflow_unet", {"equal_time_fraction": 1.5}, "equal_time_fraction"),
        ("shortcut_unet", {"num_inference_steps": 10}, "a power of two <= max_steps / 2"),
        ("shortcut_unet", {"num_inference_steps": 128}, "a power of two <= max_steps / 2"),
        ("shortcut_unet", {"max_steps": 96}, "max_steps must be a power of two"),
        ("shortcut_unet", {"bootstrap_fraction": 0.0}, "bootstrap_fraction"),
        ("flow_unet", {"n_action_steps": 12}, "n_action_steps"),
        ("flow_unet", {"reflow_teacher_steps": 0}, "reflow_teacher_steps must be >= 1"),
        ("flow_unet", {"chain_time": 1.0}, r"chain_time must be in \[0, 1\)"),
        ("flow_unet", {"stall_distance": -0.1}, "stall_distance must be >= 0"),
        ("flow_unet", {"stall_distance": float("nan")}, "stall_distance must be >= 0"),
        ("flow_unet", {"noise_correlation": 1.5}, r"noise_correlation must be in \[0, 1\]"),
        ("ofp_unet", {"noise_correlation": float("nan")}, r"noise_correlation must be in \[0, 1\]"),
        ("flow_unet", {"num_candidates": 2}, "num_candidates must be 1 or an integer >= 4"),
        ("consistency_unet", {"num_candidates": 0}, "num_candidates must be 1 or an integer >= 4"),
        ("flow_unet", {"num_candidates": 4, "noise_correlation": 0.5}, "does not combine with noise_correlation"),
        ("flow_unet", {"stall_candidates": 0}, "stall_candidates must be an integer >= 1"),
        ("flow_unet", {"stall_candidates": 4}, "needs stall_distance > 0"),
        ("ofp_unet", {"stall_candidates": 4, "stall_distance": 0.1, "num_candidates": 4}, "does not combine"),
        ("flow_unet", {"reflow_pairs_path": "p", "reflow_teacher_path": "t"}, "Set one of"),
        ("dmd_unet", {"num_inference_steps": 2}, "one UNet call per chunk"),
        ("dmd_unet", {"dmd_time_min": 0.5, "dmd_time_max": 0.5}, "dmd_time_min < dmd_time_max"),
        ("dmd_unet", {"fake_lr_scale": 0.0}, "fake_lr_scale must be > 0"),
        ("consistency_unet", {"teacher_step": 0.0}, r"teacher_step must be in \(0, 1\]"),
        ("consistency_unet", {"consistency_fraction": 0.0}, r"consistency_fraction must be in \(0, 1\]"),
        ("consistency_unet", {"huber_c": float("nan")}, "huber_c must be > 0"),
        ("consistency_unet", {"chain_time": -0.1}, r"chain_time must be in \[0, 1\)"),
        ("consistency_unet", {"flow_matching_loss": "l1"}, "Unknown flow_matching_loss 'l1'"),
        ("ofp_unet", {"guidance_fraction": 1.5}, r"guidance_fraction must be in \[0, 1\]"),
        ("ofp_unet", {"consistency_fraction": 0.6, "guidance_fraction": 0.5}, "must be <= 1"),
        ("ofp_unet", {"condition_dropout": 0.0}, "set condition_dropout > 0"),
        ("ofp_unet", {"guidance_scale": float("inf")}, "guidance_scale must be finite and >= 0"),
        ("ofp_unet", {"condition_dropout": 1.0}, r"condition_dropout must be in \[0, 1\)"),
        ("ofp_unet", {"guidance_units": "score"}, "Unknown guidance_units 'score'"),
        ("ofp_unet", {"guidance_start_step": -1}, "guidance_start_step must be >= 0"),
        ("ofp_unet", {"contraction_steps": 0}, "contraction_steps must be >= 1"),
    ],
)
def test_bad_configuration_fails_at_config_time(policy_type, overrides, message):
    with pytest.raises(PolicyConfigError, match=message):
        tiny_config(policy_type, **overrides)


@pytest.mark.parametrize("policy_type", POLICY_TYPES)
def test_a_bad_value_in_a_checkpoint_config_names_its_reason(policy_type, tmp_path):
    """LeRobot builds a checkpoint's config with draccus, which turns a ValueError into its own
    "Couldn't instantiate class"; the plugin's error passes through with the reason."""
    tiny_policy(policy_type).save_pretrained(tmp_path)
    config = json.loads((tmp_path / "config.json").read_text())
    (tmp_path / "config.json").write_text(json.dumps(config | {"n_action_steps": 12}))
    with pytest.raises(PolicyConfigError, match=r"n_action_steps \(12\) must be <= horizon - n_obs_steps \+ 1"):
        PreTrainedConfig.from_pretrained(tmp_path)


def test_reflow_files_are_opened_at_the_first_training_step_and_checked_there(tmp_path):
    missing = tiny_policy("flow_unet", reflow_pairs_path=str(tmp_path / "missing.safetensors"))  # builds
    with pytest.raises(FileNotFoundError, match="is not a file: draw it with lerobot-flowpolicies-reflow-pairs"):
        missing.forward(fork_batch(4))
    tiny_policy("meanflow_unet").save_pretrained(tmp_path / "meanflow")
    with pytest.raises(TypeError, match="holds a 'meanflow_unet' policy, not a 'flow_unet' policy"):
        tiny_policy("flow_unet", reflow_teacher_path=str(tmp_path / "meanflow")).forward(fork_batch(4))
    tiny_policy("flow_unet", horizon=16, n_action_steps=8).save_pretrained(tmp_path / "long")
    with pytest.raises(ValueError, match="differ in horizon: 16 vs 8"):
        tiny_policy("flow_unet", reflow_teacher_path=str(tmp_path / "long")).forward(fork_batch(4))


@pytest.mark.parametrize("source", ["reflow_pairs_path", "reflow_teacher_path"])
def test_a_reflow_student_loads_and_acts_without_its_teacher_or_pairs(source, tmp_path):
    tiny_policy("flow_unet").save_pretrained(tmp_path / "teacher")
    pairs = save_reflow_pairs(
        torch.randn(FORK_FRAMES, 2, HORIZON, 2),
        torch.randn(FORK_FRAMES, 2, HORIZON, 2),
        {"horizon": HORIZON, "n_obs_steps": N_OBS},
        tmp_path / "pairs.safetensors",
    )
    path = {"reflow_pairs_path": str(pairs), "reflow_teacher_path": str(tmp_path / "teacher")}[source]
    student = tiny_policy("flow_unet", num_inference_steps=1, **{source: path})
    train(student, 2)
    student.save_pretrained(tmp_path / "student")
    shutil.rmtree(tmp_path / "teacher")
    pairs.unlink()
    loaded = get_policy_class("flow_unet").from_pretrained(tmp_path / "student")
    assert getattr(loaded.config, source) == path  # kept as a record of how it was trained
    obs = {k: v[:1, -1] for k, v in fork_batch(1).items() if k.startswith("observation")}
    noise = torch.randn(1, HORIZON, 2)
    loaded.reset()
    student.reset()
    assert torch.equal(loaded.select_action(dict(obs), noise=noise), student.select_action(dict(obs), noise=noise))


@pytest.mark.parametrize("policy_type", POLICY_TYPES)
@pytest.mark.parametrize("key", ["observation.state", "observation.environment_state"])
def test_a_non_finite_observation_is_refused_with_its_key(policy_type, key):
    policy = tiny_policy(policy_type).eval()
    obs = {k: v[:1, -1] for k, v in fork_batch(1).items() if k.startswith("observation")}
    policy.select_action(dict(obs))  # a finite observation acts
    obs[key] = obs[key].clone()
    obs[key][0, 0] = float("nan")
    for act in (policy.select_action, policy.predict_action_chunk):
        with pytest.raises(ValueError, match=f"Observation '{key}' holds non-finite values"):
            act(dict(obs))
    obs[key][0, 0] = float("inf")
    with pytest.raises(ValueError, match="NaN or inf"):
        policy.select_action(dict(obs))


@pytest.mark.parametrize("coupling", ["online_teacher", "fixed_pairs"])
def test_reflow_student_learns_the_teachers_straight_paths(coupling):
    """From fresh noise, one student step reproduces the teacher's 10-step ODE map far better than the
    teacher's own single step does, and so lands nearer the demonstrated branches; the teacher stays out of
    the student's modules and state."""
    values, student = CHECKS[f"reflow_{coupling}"].run()
    CHECKS[f"reflow_{coupling}"].assert_bounds(values)
    assert not any(name.startswith("_reflow") for name, _ in student.named_modules())
    assert all(not k.startswith("_reflow") for k in student.state_dict())
    if coupling == "online_teacher":
        teacher_model = student.diffusion.reflow_teacher()
        assert not teacher_model.training and not any(p.requires_grad for p in teacher_model.parameters())


def test_reflow_pairs_are_read_by_frame_index(tmp_path):
    noise, action = torch.randn(5, 2, HORIZON, 2), torch.randn(5, 2, HORIZON, 2)
    pairs = save_reflow_pairs(noise, action, {"horizon": HORIZON, "n_obs_steps": N_OBS}, tmp_path / "p.safetensors")
    model = tiny_policy("flow_unet", reflow_pairs_path=str(pairs)).diffusion
    index = torch.tensor([4, 0, 4, 2, 2, 2])
    x0, x1 = model.reflow_pair(index)
    for i, frame in enumerate(index.tolist()):
        (k,) = [k for k in range(2) if torch.equal(noise[frame, k], x0[i])]
        torch.testing.assert_close(x1[i], action[frame, k])
    with pytest.raises(IndexError, match="outside the reflow pairs' 5 frames"):
        model.reflow_pair(torch.tensor([5]))
    longer = tiny_policy("flow_unet", horizon=16, reflow_pairs_path=str(pairs)).diffusion
    with pytest.raises(ValueError, match="horizon=8, the student 16"):
        longer.reflow_pair(index)


def test_an_interrupted_reflow_pairs_write_leaves_no_table(tmp_path, monkeypatch):
    from lerobot_flowpolicies.common import reflow_pairs

    def interrupted(tensors, path, metadata):
        Path(path).write_bytes(b"half a table")
        raise KeyboardInterrupt

    monkeypatch.setattr(reflow_pairs, "save_file", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_reflow_pairs(torch.zeros(1, 1, HORIZON, 2), torch.zeros(1, 1, HORIZON, 2), {}, tmp_path / "p.safetensors")
    assert not (tmp_path / "p.safetensors").exists()


def test_every_registered_type_is_a_lerobot_diffusion_policy_with_our_model_and_card():
    for policy_type, entry in POLICY_TYPES.items():
        cls = get_policy_class(policy_type)
        assert issubclass(cls, UnetChunkPolicy) and cls.name == policy_type and cls.config_class is entry.config_class
        assert entry.description in make_model_card(tiny_config(policy_type), "user/data").text


@pytest.mark.parametrize("policy_type", [t for t in POLICY_TYPES if t not in ("regression_unet", "dmd_unet")])
def test_training_times_follow_the_configured_law(policy_type, tmp_path):
    """time_distribution=logit_normal with its mean and std reaches every type that samples times."""
    one_bootstrap_row = {"bootstrap_fraction": 1 / 64} if policy_type == "shortcut_unet" else {}  # 63 rows from the law
    law = {"time_distribution": "logit_normal", "logit_normal_mean": 2.0, "logit_normal_std": 0.1}
    policy = trainable_policy(policy_type, tmp_path, **law, **one_bootstrap_row)
    model, times = policy.diffusion, []
    if hasattr(model, "velocity"):
        network = model.velocity
        model.velocity = lambda x, t, cond: times.append(t) or network(x, t, cond)
    else:
        network = model.average_velocity
        model.average_velocity = lambda z, t, t_end, cond: times.append(t) or network(z, t, t_end, cond)
    torch.manual_seed(0)
    model.compute_loss(fork_batch(64))
    t = max(times, key=len)[-32:]  # rows drawn from the law in the batch-wide call of every type (MeanFlow's t is
    # the smaller of two draws)
    assert bool(((t > torch.sigmoid(torch.tensor(1.5))) & (t < torch.sigmoid(torch.tensor(2.5)))).all()), t


def test_flow_at_ddpm_times_trains_at_the_noise_levels_of_lerobots_diffusion_scheduler():
    """time_distribution=ddpm: every training time is the linear path's time of one of LeRobot diffusion's DDPM
    noise levels (its own scheduler, built from the same config fields)."""
    diffusion = DiffusionPolicy(tiny_config("diffusion"))
    times, _ = ddpm_times(diffusion.diffusion.noise_scheduler.alphas_cumprod)
    policy = tiny_policy("flow_unet", time_distribution="ddpm")
    model, drawn = policy.diffusion, []
    network = model.velocity
    model.velocity = lambda x, t, cond: drawn.append(t) or network(x, t, cond)
    torch.manual_seed(0)
    model.compute_loss(fork_batch(64))
    assert bool(torch.isin(drawn[0], times).all()) and float(drawn[0].mean()) > 0.6  # weighted towards the data


def test_padded_actions_are_left_out_of_the_loss_when_asked():
    # regression's UNet input does not depend on the actions, so garbage there may change nothing
    policy = tiny_policy("regression_unet", do_mask_loss_for_padding=True)
    batch = fork_batch(8)
    batch["action_is_pad"][:, -3:] = True
    garbage = dict(batch, action=batch["action"].clone())
    garbage["action"][:, -3:] = 1e3
    torch.manual_seed(0)
    loss, _ = policy.forward(batch)
    torch.manual_seed(0)
    loss_garbage, _ = policy.forward(garbage)
    torch.testing.assert_close(loss, loss_garbage)


@pytest.mark.parametrize("policy_type", ["regression_unet", "flow_unet", "meanflow_unet"])
def test_keypoints_are_normalized_like_the_agent_position(policy_type):
    """Push-T's keypoints (an ENV feature, in pixels) reach the UNet in [-1, 1], not raw."""
    from lerobot.policies.factory import make_pre_post_processors

    span = {"min": torch.zeros(2), "max": torch.full((2,), 512.0)}
    stats = {
        "observation.state": span,
        "observation.environment_state": {"min": torch.zeros(4), "max": torch.full((4,), 512.0)},
        "action": span,
    }
    preprocess, _ = make_pre_post_processors(tiny_config(policy_type), dataset_stats=stats)
    batch = preprocess(
        {"observation.state": torch.full((1, 2), 512.0), "observation.environment_state": torch.full((1, 4), 512.0)}
    )
    assert torch.allclose(batch["observation.environment_state"], torch.ones(1, 4))
    assert torch.allclose(batch["observation.state"], torch.ones(1, 2))


def test_the_model_card_lists_each_result_with_the_flags_that_evaluate_it():
    row = {"setting": "s", "nfe": 1, "n_episodes": 500, "env_seeds": (100000, 100499), "pc_success": 41.2}
    results = [
        row | {"flags": "--policy.num_inference_steps=1", "avg_max_reward": 0.93},
        row | {"flags": "--policy.sampling_temperature=0.5", "avg_max_reward": 0.899},
    ]
    card = make_model_card(tiny_config("flow_unet"), "user/data", results=results).text
    assert "| s | `--policy.num_inference_steps=1` | 1 | 500 (100000-100499) | 41% | 0.930 |" in card
    assert "| s | `--policy.sampling_temperature=0.5` | 1 | 500 (100000-100499) | 41% | 0.899 |" in card


def test_the_card_of_lerobots_own_diffusion_says_it_needs_lerobot_alone():
    card = make_model_card(tiny_config("diffusion"), "user/data").text
    assert "loads with LeRobot alone" in card and "pip install" not in card
    assert "pip install lerobot_policy_flowpolicies" in make_model_card(tiny_config("flow_unet"), "user/data").text
