"""The consistency-distillation student: where its weights start, what it trains, what it ships."""

import pytest
import torch
from lerobot.policies.factory import get_policy_class
from policy_helpers import HORIZON, fork_batch, sample_chunks, tiny_policy, train, trainable_policy


def test_the_student_starts_as_its_init_checkpoints_euler_steps_once_per_run(tmp_path):
    init = tiny_policy("flow_unet", seed=5)
    init.save_pretrained(tmp_path / "init")
    policy = trainable_policy("consistency_unet", tmp_path, student_init_path=str(tmp_path / "init"))
    policy.diffusion.warm_start()
    z, cond = torch.randn(6, HORIZON, 2), init.diffusion.encode_observations(fork_batch(6))
    t = torch.tensor([0.0, 0.1, 0.3, 0.5, 0.7, 0.9])
    for t_end in (t, torch.ones(6), (t + 1) / 2):
        torch.testing.assert_close(
            policy.diffusion.average_velocity(z, t, t_end, cond), init.diffusion.velocity(z, t, cond), rtol=0, atol=1e-6
        )
    train(policy, 2, lr=1e-3)
    policy.save_pretrained(tmp_path / "student")
    resumed = get_policy_class("consistency_unet").from_pretrained(tmp_path / "student")
    resumed.diffusion.warm_start()  # a resumed run keeps its trained weights
    torch.testing.assert_close(resumed.diffusion.state_dict(), policy.diffusion.state_dict(), rtol=0, atol=0)
    assert not torch.equal(policy.diffusion.unet.final_conv[1].weight, init.diffusion.unet.final_conv[1].weight)


def test_without_an_init_checkpoint_the_student_starts_as_its_teacher(tmp_path):
    policy = trainable_policy("consistency_unet", tmp_path)
    policy.diffusion.warm_start()
    teacher = policy.diffusion.teacher().diffusion
    z, t, cond = torch.randn(4, HORIZON, 2), torch.rand(4), teacher.encode_observations(fork_batch(4))
    torch.testing.assert_close(
        policy.diffusion.average_velocity(z, t, torch.ones(4), cond), teacher.velocity(z, t, cond), rtol=0, atol=1e-6
    )


def test_only_the_student_learns_and_the_teacher_stays_out_of_its_checkpoint(tmp_path):
    policy = trainable_policy("consistency_unet", tmp_path)
    loss, _ = policy.forward(fork_batch(16))
    loss.backward()
    assert all(p.grad is None for p in policy.diffusion.teacher().parameters())
    assert not any(key.startswith("_teacher") for key in policy.state_dict())
    assert policy.diffusion.unet.final_conv[1].weight.grad.any()


def test_the_student_makes_one_unet_call_per_jump(tmp_path):
    policy = trainable_policy("consistency_unet", tmp_path)
    train(policy, 2, lr=1e-3)
    sample_chunks(policy, 4)
    assert policy.nfe_per_chunk == 1
    policy.config.num_inference_steps = 2
    sample_chunks(policy, 4)
    assert policy.nfe_per_chunk == 2


def test_training_without_a_teacher_or_from_another_network_names_the_fix(tmp_path):
    with pytest.raises(ValueError, match="set --policy.teacher_path"):
        tiny_policy("consistency_unet").forward(fork_batch(4))
    tiny_policy("flow_unet", down_dims=(16, 32)).save_pretrained(tmp_path / "narrow")
    with pytest.raises(ValueError, match="network differs from the student's"):
        trainable_policy("consistency_unet", tmp_path, student_init_path=str(tmp_path / "narrow")).forward(
            fork_batch(4)
        )
