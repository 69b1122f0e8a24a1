"""The actions the shipped checkpoints (report/checkpoints/*) give for fixed observations and noise.

    python tests/shipped_actions.py      # writes tests/data/shipped_actions.safetensors

`test_shipped_checkpoints.py` compares a fresh computation with the recorded file, so that a change to the
plugin that changes what a shipped checkpoint does fails a test. The file records the machine it was written on:
on that CPU model, with the same torch CPU capability (the vector kernels torch runs: one model name, "AMD EPYC",
covers CPUs with and without AVX-512) and torch threads, the actions must be equal bit for bit; other kernels, or
another thread count, may round differently (measured: 1 and 2 threads differ in the last bits).
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch
from conftest import TORCH_THREADS
from safetensors.torch import save_file

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env
from lerobot_flowpolicies.study.evaluation import load_policy
from lerobot_flowpolicies.study.machine import cpu_model

REPO = Path(__file__).resolve().parents[1]
CHECKPOINTS = sorted(p for p in (REPO / "report/checkpoints").iterdir() if (p / "config.json").is_file())
RECORD = REPO / "tests/data/shipped_actions.safetensors"
BATCH = 4
ENV_KEYS = {"observation.state": "agent_pos", "observation.environment_state": "environment_state"}


@torch.no_grad()
def shipped_actions(checkpoint: Path) -> torch.Tensor:
    """(BATCH, n_action_steps, action_dim) actions, in the env's units, for the first observations of gym-pusht
    episodes with env seeds 0 .. BATCH - 1 and fixed prior noise (and seed), through the checkpoint's own processors."""
    policy, preprocess, postprocess = load_policy(checkpoint)
    config = policy.config
    env = make_pusht_env()
    first = [env.reset(seed=seed)[0] for seed in range(BATCH)]
    obs = {key: torch.tensor(np.stack([o[name] for o in first]), dtype=torch.float32) for key, name in ENV_KEYS.items()}
    batch = {key: value[:, None].expand(-1, config.n_obs_steps, -1) for key, value in obs.items()}
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(BATCH, config.horizon, config.action_feature.shape[0], generator=g)
    policy.reset()
    torch.manual_seed(0)  # for noise drawn while sampling (DDPM's steps)
    return postprocess(policy.predict_action_chunk(preprocess(batch), noise=noise))


def main() -> None:
    torch.set_num_threads(TORCH_THREADS)  # the suite's
    tensors = {path.name: shipped_actions(path).contiguous() for path in CHECKPOINTS}
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    save_file(
        tensors,
        str(RECORD),
        metadata={
            "cpu_model": cpu_model(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch_threads": str(torch.get_num_threads()),
            "torch": torch.__version__,
        },
    )
    print(f"Wrote {RECORD.relative_to(REPO)}: {json.dumps({k: list(v.shape) for k, v in tensors.items()})}")


if __name__ == "__main__":
    sys.exit(main())
