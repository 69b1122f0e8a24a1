"""The shipped checkpoints load and act as when they were exported (tests/shipped_actions.py)."""

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file
from shipped_actions import CHECKPOINTS, RECORD, shipped_actions

from lerobot_flowpolicies.study.machine import cpu_model

RECORDED = load_file(str(RECORD))
with safe_open(str(RECORD), "pt") as f:
    RECORDED_ON = f.metadata()
SAME_MACHINE = RECORDED_ON["cpu_model"] == cpu_model() and int(RECORDED_ON["torch_threads"]) == torch.get_num_threads()


@pytest.mark.parametrize("checkpoint", CHECKPOINTS, ids=lambda p: p.name)
def test_a_shipped_checkpoint_gives_its_recorded_actions(checkpoint):
    """Bit for bit on the CPU model and torch threads the record was written with; elsewhere to within 0.01 px
    (Push-T's actions are pixels in [0, 512]; 1 and 2 threads differ by up to 2e-4 px on one machine)."""
    assert checkpoint.name in RECORDED, (
        f"no recorded actions for {checkpoint.name}: run python tests/shipped_actions.py"
    )
    actions = shipped_actions(checkpoint)
    machine = (
        f"recorded on {RECORDED_ON['cpu_model']} with {RECORDED_ON['torch_threads']} torch threads, "
        f"run on {cpu_model()} with {torch.get_num_threads()}"
    )
    if SAME_MACHINE:
        assert torch.equal(actions, RECORDED[checkpoint.name]), f"actions differ from the record ({machine})"
    else:
        torch.testing.assert_close(
            actions, RECORDED[checkpoint.name], rtol=0, atol=1e-2, msg=lambda m: f"{m} ({machine})"
        )
