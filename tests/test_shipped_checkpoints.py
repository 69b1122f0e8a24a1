"""The shipped checkpoints load and act as when they were exported (tests/shipped_actions.py)."""

import json
import re

import pytest
import torch
from conftest import load_script
from lerobot.configs.policies import PreTrainedConfig
from policy_helpers import tiny_policy
from safetensors import safe_open
from safetensors.torch import load_file
from shipped_actions import CHECKPOINTS, RECORD, REPO, shipped_actions

from lerobot_flowpolicies.study.machine import cpu_model

RECORDED = load_file(str(RECORD))
with safe_open(str(RECORD), "pt") as f:
    RECORDED_ON = f.metadata()
SAME_MACHINE = (
    RECORDED_ON["cpu_model"] == cpu_model()
    and RECORDED_ON["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    and int(RECORDED_ON["torch_threads"]) == torch.get_num_threads()
)


@pytest.mark.parametrize("checkpoint", CHECKPOINTS, ids=lambda p: p.name)
def test_a_shipped_checkpoint_gives_its_recorded_actions(checkpoint):
    """Bit for bit on the CPU model, torch CPU capability and torch threads the record was written with; elsewhere
    to within 0.01 px (Push-T's actions are pixels in [0, 512]; 1 and 2 threads differ by up to 2e-4 px on one
    machine, two AMD EPYC hosts, one with AVX-512 kernels, by up to 1.3e-4 px)."""
    assert checkpoint.name in RECORDED, (
        f"no recorded actions for {checkpoint.name}: run python tests/shipped_actions.py"
    )
    actions = shipped_actions(checkpoint)
    machine = (
        f"recorded on {RECORDED_ON['cpu_model']} ({RECORDED_ON['cpu_capability']}) "
        f"with {RECORDED_ON['torch_threads']} torch threads, run on {cpu_model()} "
        f"({torch.backends.cpu.get_cpu_capability()}) with {torch.get_num_threads()}"
    )
    if SAME_MACHINE:
        assert torch.equal(actions, RECORDED[checkpoint.name]), f"actions differ from the record ({machine})"
    else:
        torch.testing.assert_close(
            actions, RECORDED[checkpoint.name], rtol=0, atol=1e-2, msg=lambda m: f"{m} ({machine})"
        )


def test_no_file_under_report_names_a_path_of_the_machine_it_was_made_on():
    absolute = re.compile(r"(?<![\w.~-])/(?:work|root|home|tmp|Users|mnt|opt|var|srv)/")
    texts = [p for p in (REPO / "report").rglob("*") if p.is_file() and p.suffix in {".json", ".md"}]
    assert len(texts) > 100
    assert [str(p.relative_to(REPO)) for p in texts if absolute.search(p.read_text())] == []


def test_the_exporter_clears_training_only_paths_and_sets_the_shipped_defaults(tmp_path):
    export = load_script("export_checkpoint")
    policy = tiny_policy("flow_unet", pretrained_path=str(tmp_path / "teacher"), reflow_pairs_path="/data/pairs")
    policy.save_pretrained(tmp_path)
    train = {"policy": json.loads((tmp_path / "config.json").read_text()), "output_dir": str(tmp_path / "out")}
    (tmp_path / "train_config.json").write_text(json.dumps(train | {"checkpoint_path": None}))
    export.ship_config(tmp_path, {"sampling_temperature": 0.5})
    for name in ("config.json", "train_config.json"):
        assert str(tmp_path) not in (tmp_path / name).read_text() and "/data/pairs" not in (tmp_path / name).read_text()
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    assert loaded.sampling_temperature == 0.5 and loaded.reflow_pairs_path is None and loaded.pretrained_path is None


def test_a_card_names_what_its_runs_training_started_from_and_the_steps_of_all_of_it():
    export = load_script("export_checkpoint")
    warm = {"warm_start": {"run": "flow_unet", "steps": 15_000}}
    assert export.started_from("flow_unet_reflow_warm", warm, 5_000) == (
        "the `flow_unet` run's checkpoint at step 15000 (its reflow teacher, which also drew the pairs): 20000 steps "
        "in all"
    )
    # from the committed records: the teacher's 20,000 steps and the student's 5,000 (its 15,000 within them)
    assert export.started_from("consistency_unet_ddpm_times", {}, 2_000) == (
        "`teacher_path`: the `flow_unet_ddpm_times` run's checkpoint; `student_init_path`: the "
        "`flow_unet_reflow_warm_ddpm_times` run's checkpoint (27000 steps in all)"
    )
    assert export.started_from("consistency_unet_ddpm_times_equal_budget", {}, 2_000) == (
        "`teacher_path`: the `flow_unet_ddpm_times` run's checkpoint at step 15000; `student_init_path`: the "
        "`flow_unet_reflow_warm_ddpm_times_steps3000` run's checkpoint (20000 steps in all)"
    )
    assert export.started_from("flow_unet", {}, 20_000) is None
