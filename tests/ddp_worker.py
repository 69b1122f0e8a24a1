"""Run under torchrun (2 CPU processes): train a policy a few steps with accelerate's DDP on rank-specific
batches of the tiny Push-T dataset, then check that all ranks hold identical weights and save once.

    torchrun --nproc_per_node=2 tests/ddp_worker.py --dataset-root ROOT --policy-type flow_unet --out DIR \
        [--reflow-teacher PATH]
"""

import argparse
import json

import torch
from accelerate import Accelerator
from accelerate.utils import DistributedDataParallelKwargs
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from torch.utils.data import default_collate

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dataset-root", required=True)
    p.add_argument("--policy-type", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--reflow-teacher", default=None)
    p.add_argument("--steps", type=int, default=3)
    args = p.parse_args()
    torch.set_num_threads(1)
    # find_unused_parameters=False: DDP raises if any parameter is left out of the graph.
    accelerator = Accelerator(cpu=True, kwargs_handlers=[DistributedDataParallelKwargs(find_unused_parameters=False)])
    extra = {"reflow_teacher_path": args.reflow_teacher, "reflow_teacher_steps": 2} if args.reflow_teacher else {}
    cfg = PreTrainedConfig.get_choice_class(args.policy_type)(device="cpu", down_dims=(16, 32, 64), **extra)
    dataset = LeRobotDataset(
        "flowpolicies/pusht_tiny",
        root=args.dataset_root,
        delta_timestamps={
            "observation.state": [i / 10 for i in cfg.observation_delta_indices],
            "observation.environment_state": [i / 10 for i in cfg.observation_delta_indices],
            "action": [i / 10 for i in cfg.action_delta_indices],
        },
    )
    torch.manual_seed(0)  # the same initial weights on every rank
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    initial = torch.cat([q.detach().flatten().clone() for q in policy.parameters()])
    policy, optimizer = accelerator.prepare(policy, optimizer)
    torch.manual_seed(1 + accelerator.process_index)  # rank-specific noise and data
    for _ in range(args.steps):
        idx = torch.randint(len(dataset), (4,)).tolist()
        loss, _ = policy(pre(default_collate([dataset[i] for i in idx])))
        optimizer.zero_grad()
        accelerator.backward(loss)
        optimizer.step()
    weights = torch.cat([q.detach().flatten() for q in accelerator.unwrap_model(policy).parameters()])
    gathered = accelerator.gather(weights[None])
    if accelerator.is_main_process:
        unwrapped = accelerator.unwrap_model(policy)
        unwrapped.save_pretrained(args.out)
        pre.save_pretrained(args.out)
        post.save_pretrained(args.out)
        report = {
            "world_size": accelerator.num_processes,
            "max_rank_difference": float((gathered - gathered[0]).abs().max()),
            "changed_from_init": float((gathered[0] - initial).abs().max()),
            "wrapped": type(policy).__name__,
            "teacher_wrapped": bool(args.reflow_teacher)
            and isinstance(
                unwrapped.diffusion.__dict__.get("_reflow_teacher"), torch.nn.parallel.DistributedDataParallel
            ),
        }
        with open(f"{args.out}/ddp_report.json", "w") as f:
            json.dump(report, f)
    accelerator.wait_for_everyone()


if __name__ == "__main__":
    main()
