"""LeRobot's diffusion policy as a flow teacher: its velocity field, and the consistency and DMD students trained
on it."""

import pytest
import torch
import torch.nn.functional as F  # noqa: N812
from policy_helpers import HORIZON, fork_batch, tiny_config, tiny_policy, train, trainable_policy

from lerobot_flowpolicies.common.diffusion_teacher import DiffusionVelocity, ddpm_timestep, flow_time_to_vp

# the plugin's normalisation, which the study gives diffusion too (keypoints min-max normalised)
NORMALIZATION = tiny_config("consistency_unet").normalization_mapping


def diffusion_teacher(folder, **overrides):
    """A tiny LeRobot diffusion policy trained on the fork for 20 steps and saved under `folder`."""
    policy = tiny_policy("diffusion", normalization_mapping=dict(NORMALIZATION), **overrides)
    train(policy, 20)
    policy.save_pretrained(folder)
    return policy.eval()


def vp_flow_time(a: torch.Tensor) -> torch.Tensor:
    """alphas_cumprod a -> the flow time t whose state is the variance-preserving state at a (t / (1 - t) =
    sqrt(a / (1 - a)))."""
    return a.sqrt() / (a.sqrt() + (1 - a).sqrt())


def test_flow_times_map_onto_the_ddpm_schedule():
    alphas = tiny_policy("diffusion").diffusion.noise_scheduler.alphas_cumprod
    k = torch.tensor([0, 7, 50, 98, 99])
    c, a = flow_time_to_vp(vp_flow_time(alphas[k]))
    torch.testing.assert_close(a, alphas[k])
    torch.testing.assert_close(ddpm_timestep(alphas[k], alphas), k.float(), rtol=0, atol=1e-3)
    between = ddpm_timestep((alphas[[10]] + alphas[[11]]) / 2, alphas)  # halfway in a: halfway in k
    torch.testing.assert_close(between, torch.tensor([10.5]), rtol=0, atol=1e-4)
    t = torch.linspace(0, 1, 101)
    c, a = flow_time_to_vp(t)
    torch.testing.assert_close(c * t, a.sqrt())  # c z = sqrt(a) x1 + sqrt(1 - a) x0 for z = (1 - t) x0 + t x1
    torch.testing.assert_close(c * (1 - t), (1 - a).sqrt())


def test_euler_steps_between_ddim_times_are_ddims_samples(tmp_path):
    """Unclipped, K Euler steps of the velocity from the flow time of DDIM's first timestep (the noise scaled onto
    the flow's state there) to t = 1, stepping at the flow times of its other timesteps, give LeRobot's DDIM-K."""
    policy = diffusion_teacher(tmp_path, noise_scheduler_type="DDIM", num_inference_steps=4, clip_sample=False)
    model = policy.diffusion
    velocity = DiffusionVelocity(model)
    noise = torch.randn(3, HORIZON, 2)
    with torch.no_grad():
        cond = velocity.encode_observations(fork_batch(3))
        ddim = model.conditional_sample(3, global_cond=cond, noise=noise)
        times = [*vp_flow_time(model.noise_scheduler.alphas_cumprod[model.noise_scheduler.timesteps]), 1.0]
        z = noise / flow_time_to_vp(times[0])[0]
        for t, t_next in zip(times[:-1], times[1:], strict=True):
            z = z + (t_next - t) * velocity.velocity(z, torch.full((3,), float(t)), cond)
    torch.testing.assert_close(z, ddim, rtol=1e-4, atol=1e-4)
    assert not torch.allclose(ddim, noise)


def test_the_velocity_clips_the_denoised_chunk_as_the_scheduler_does(tmp_path):
    model = diffusion_teacher(tmp_path).diffusion
    velocity = DiffusionVelocity(model)
    z, t = 3 * torch.randn(4, HORIZON, 2), torch.tensor([0.0, 0.3, 0.7, 1.0])
    with torch.no_grad():
        cond = velocity.encode_observations(fork_batch(4))
        v = velocity.velocity(z, t, cond)
        c, a = flow_time_to_vp(t)
        a = a.clamp(model.noise_scheduler.alphas_cumprod[-1], model.noise_scheduler.alphas_cumprod[0])
        x = c[:, None, None] * z
        noise = model.unet(x, ddpm_timestep(a, velocity.alphas_cumprod), global_cond=cond)
        x1 = ((x - (1 - a)[:, None, None].sqrt() * noise) / a[:, None, None].sqrt()).clamp(-1, 1)
    assert torch.isfinite(v).all()
    torch.testing.assert_close(v, x1 - noise)
    assert (v + noise).abs().max() <= 1 + 1e-6


def test_a_consistency_student_trains_against_a_diffusion_teacher_from_a_flow_start(tmp_path):
    teacher = diffusion_teacher(tmp_path / "diffusion")
    start = tiny_policy("flow_unet", seed=3)
    start.save_pretrained(tmp_path / "start")
    policy = tiny_policy(
        "consistency_unet", teacher_path=str(tmp_path / "diffusion"), student_init_path=str(tmp_path / "start")
    )
    loaded = policy.diffusion.teacher().diffusion
    assert isinstance(loaded, DiffusionVelocity)
    torch.testing.assert_close(loaded.model.state_dict(), teacher.diffusion.state_dict(), rtol=0, atol=0)
    losses = train(policy, 30, lr=1e-3)
    assert all(map(torch.isfinite, map(torch.tensor, losses)))
    assert sum(losses[-5:]) < sum(losses[:5])
    assert not any(key.startswith("_teacher") for key in policy.state_dict())
    obs = {key: value[:, -1] for key, value in fork_batch(2).items() if key.startswith("observation.")}
    assert policy.select_action(obs).shape == (2, 2)


def test_a_dmd_generator_trains_against_a_diffusion_teacher_whose_copy_learns_ddpms_noise_loss(tmp_path):
    """The fake network starts as the diffusion teacher's UNet and is read as it is, so the generator's first
    gradient is zero; it is fitted with DDPM's noise loss on the generated chunks, not flow matching's."""
    teacher = diffusion_teacher(tmp_path / "diffusion")
    tiny_policy("flow_unet", seed=3).save_pretrained(tmp_path / "start")
    policy = tiny_policy(
        "dmd_unet", teacher_path=str(tmp_path / "diffusion"), generator_init_path=str(tmp_path / "start")
    )
    loss, _ = policy.forward(fork_batch(16))
    loss.backward()
    model = policy.diffusion
    torch.testing.assert_close(model.fake_unet.state_dict(), teacher.diffusion.unet.state_dict(), rtol=0, atol=0)
    fake = {id(p) for p in model.fake_unet.parameters()}
    assert all(p.grad is None or not p.grad.any() for p in model.parameters() if id(p) not in fake)
    assert any(p.grad.any() for p in model.fake_unet.parameters())

    velocity = model.teacher().diffusion
    x, cond = torch.randn(8, HORIZON, 2), velocity.encode_observations(fork_batch(8)).detach()
    torch.manual_seed(0)
    fake_loss = model.fake_loss(x, cond)
    torch.manual_seed(0)
    t = torch.rand(8)  # the config's uniform time law, drawn as `sample_time` draws it
    noise = torch.randn_like(x)
    z = (1 - t[:, None, None]) * noise + t[:, None, None] * x
    torch.testing.assert_close(fake_loss, F.mse_loss(velocity.noise(z, t, cond, unet=model.fake_unet), noise))

    losses = train(policy, 20, lr=1e-3)
    assert all(map(torch.isfinite, map(torch.tensor, losses)))
    assert not torch.equal(
        model.unet.final_conv[1].weight, tiny_policy("flow_unet", seed=3).diffusion.unet.final_conv[1].weight
    )
    assert not any(key.startswith("_teacher") for key in policy.state_dict())


def test_a_diffusion_teacher_without_a_flow_start_or_of_another_shape_names_the_fix(tmp_path):
    diffusion_teacher(tmp_path / "diffusion")
    with pytest.raises(ValueError, match="set --policy.student_init_path to a flow_unet checkpoint"):
        tiny_policy("consistency_unet", teacher_path=str(tmp_path / "diffusion")).forward(fork_batch(4))
    with pytest.raises(ValueError, match="set --policy.generator_init_path to a flow_unet checkpoint"):
        tiny_policy("dmd_unet", teacher_path=str(tmp_path / "diffusion")).forward(fork_batch(4))
    tiny_policy("diffusion", horizon=16).save_pretrained(tmp_path / "long")
    with pytest.raises(ValueError, match="Teacher and student differ in horizon"):
        trainable_policy("consistency_unet", tmp_path, teacher_path=str(tmp_path / "long")).forward(fork_batch(4))
    tiny_policy("regression_unet").save_pretrained(tmp_path / "regression")
    with pytest.raises(TypeError, match="a teacher is one of"):
        trainable_policy("consistency_unet", tmp_path, teacher_path=str(tmp_path / "regression")).forward(fork_batch(4))
