import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
import torch
from conftest import load_script
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from policy_helpers import fork_batch, tiny_config, tiny_policy

from lerobot_flowpolicies.common.configuration_unet_policy import ChainedSamplingConfig, GenerativeUnetConfig
from lerobot_flowpolicies.study import runner, settings
from lerobot_flowpolicies.study.benchmark import stalled_chunk_latencies
from lerobot_flowpolicies.study.in_memory_dataset import InMemoryWindows
from lerobot_flowpolicies.study.runner import Study, evaluation_points, settings_of, write_result
from lerobot_flowpolicies.study.settings import (
    EPISODE_SAMPLING_OPTIONS,
    FINAL_ONLY,
    LARGE_EVAL,
    SETTINGS,
    reflow_source,
    run_steps,
)
from lerobot_flowpolicies.study.tables import (
    SCREEN_EPISODES,
    far_off_overlap_table,
    gif_row,
    held_out_table,
    inherited,
    large_eval_table,
    plot_nfe,
    seed_table,
)
from lerobot_flowpolicies.study.train import log_counts_in_full, parse_train_log


def test_in_memory_windows_equal_lerobot_dataset_items(tiny_pusht):
    cfg = tiny_config("flow_unet", horizon=16, n_action_steps=8)
    delta = {
        k: [i / 10 for i in cfg.observation_delta_indices]
        for k in ("observation.state", "observation.environment_state")
    }
    dataset = LeRobotDataset(
        tiny_pusht.repo_id,
        root=tiny_pusht.root,
        delta_timestamps=delta | {"action": [i / 10 for i in cfg.action_delta_indices]},
    )
    windows = InMemoryWindows(dataset)
    assert len(windows) == len(dataset) and windows.meta is dataset.meta
    ends = dataset.meta.episodes["dataset_to_index"]
    for idx in (0, 1, ends[0] - 1, ends[0], ends[0] + 3, len(dataset) - 2, len(dataset) - 1):
        expected, got = dataset[idx], windows[idx]
        assert expected.keys() == got.keys()
        for key, value in expected.items():
            if isinstance(value, str):
                assert got[key] == value
            else:
                assert got[key].dtype == value.dtype and torch.equal(got[key], value), (idx, key)
    assert bool(windows[0]["action_is_pad"][0]) and bool(windows[len(dataset) - 1]["action_is_pad"][-1])


def test_in_memory_windows_refuse_image_datasets(tmp_path, pusht_zarr):
    from lerobot_flowpolicies.datasets.pusht_zarr import convert

    with pytest.raises(ValueError, match="holds no images"):
        InMemoryWindows(convert(pusht_zarr, "flowpolicies/img", tmp_path / "img", with_images=True, max_episodes=1))


def test_parse_train_log_reads_lerobot_train_lines():
    text = (
        "INFO 2026-12-15 ot_train.py:641 step:200 smpl:13K ep:100 epch:0.50 loss:0.123 grdn:1.5 lr:1.0e-04 "
        "updt_s:0.130 data_s:0.004 smp/s:480\n"
        "INFO ot_train.py:641 step:1K smpl:64K ep:500 epch:2.5 loss:0.050 grdn:0.9 lr:9.0e-05 "
        "updt_s:0.120 data_s:0.003\n"
    )
    assert parse_train_log(text) == [
        {"step": 200, "loss": 0.123, "update_s": 0.130, "data_s": 0.004},
        {"step": 1000, "loss": 0.050, "update_s": 0.120, "data_s": 0.003},
    ]


def test_the_study_trainer_logs_steps_in_full(monkeypatch):
    from lerobot.utils import logging_utils

    monkeypatch.setattr(logging_utils, "format_big_number", logging_utils.format_big_number)  # undone after
    tracker = logging_utils.MetricsTracker(
        64, 25_650, 206, {"loss": logging_utils.AverageMeter("loss", ":.3f")}, initial_step=15_200
    )
    tracker.metrics["loss"].update(0.5)

    def logged_step() -> int:
        return parse_train_log(f"{tracker} updt_s:0.130 data_s:0.004")[0]["step"]

    assert logged_step() == 15_000  # lerobot-train's "step:15K"
    log_counts_in_full()
    assert logged_step() == 15_200


def test_an_equal_wall_run_gets_the_steps_that_cost_the_reference_runs_wall_time():
    bench = {
        "rows": [
            {"setting": "diffusion_ddpm100", "train_step_s": 0.22},
            {"setting": "meanflow_unet_k1", "train_step_s": 0.40},
        ]
    }
    assert run_steps("meanflow_unet", 20_000, bench) == 20_000
    assert run_steps("meanflow_unet_equal_wall", 20_000, bench) == 11_000
    with pytest.raises(ValueError, match="benchmark_policies"):
        run_steps("meanflow_unet_equal_wall", 20_000, {"rows": []})


# A stand-in for the study trainer: saves each checkpoint of argv[2] (comma-separated steps) under argv[1] as
# lerobot-train does (re-linking checkpoints/last), waits until the runner has seen it (argv[1]/seen_<step>),
# then exits with argv[3].
FAKE_TRAINER = """
import sys, time
from pathlib import Path
out, steps, code = Path(sys.argv[1]), [int(s) for s in sys.argv[2].split(",")], int(sys.argv[3])
for step in steps:
    (out / "checkpoints" / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    (out / "checkpoints" / "last.tmp").symlink_to(f"{step:06d}")
    (out / "checkpoints" / "last.tmp").replace(out / "checkpoints" / "last")
    deadline = time.monotonic() + 30
    while not (out / f"seen_{step}").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
sys.exit(code)
"""


@pytest.fixture
def pusht_study(tmp_path):
    """The study of this repository with its work folder, results and GIFs in tmp_path, polling every 10 ms."""
    repo = Path(__file__).parents[1]
    return Study(repo, tmp_path, tmp_path / "results", tmp_path / "gifs", poll_s=0.01, pause_poll_s=0.01)


def planned(study, policies: list[str]) -> list[tuple[str, int, int | None]]:
    """(run, steps, teacher_step) of each run `study.run(policies, 20_000)` trains and evaluates, in order, none of
    it carried out."""
    calls = []
    study.train_and_evaluate = lambda run, steps, budget, teacher_step: calls.append((run, steps, teacher_step))
    study.run(policies, 20_000)
    return calls


def train_fake(study, steps: tuple[int, ...], exit_code: int = 0) -> list[tuple[int, int, float]]:
    """Run the fake trainer under the study runner; the segments it yields."""
    cmd = [sys.executable, "-c", FAKE_TRAINER, str(study.work / "run"), ",".join(map(str, steps)), str(exit_code)]
    segments = []
    with study.trainer_process("run", cmd) as trainer:
        for segment in study.saved_checkpoints("run", trainer, 0):
            segments.append(segment)
            (study.work / "run" / f"seen_{segment[1]}").touch()
    return segments


def test_the_study_runner_yields_each_saved_checkpoint_once(pusht_study):
    assert [(a, b) for a, b, _ in train_fake(pusht_study, (100, 200, 300))] == [(0, 100), (100, 200), (200, 300)]


def test_the_study_runner_leaves_the_pause_out_of_the_wall_time(pusht_study):
    pusht_study.pause_file.touch()
    threading.Timer(2.0, pusht_study.pause_file.unlink).start()
    start = time.perf_counter()
    ((_, _, wall),) = train_fake(pusht_study, (100,))
    assert time.perf_counter() - start > 2.0  # it waited for the PAUSE file to go
    assert wall < 1.0


def test_the_study_runner_fails_on_a_nonzero_exit_and_terminates_the_trainer_on_errors(pusht_study):
    with pytest.raises(SystemExit, match=r"training run failed \(exit 3\)"):
        train_fake(pusht_study, (100,), exit_code=3)
    sleeper = [sys.executable, "-c", "import time; time.sleep(60)"]
    with pytest.raises(RuntimeError), pusht_study.trainer_process("run", sleeper) as trainer:
        raise RuntimeError
    assert trainer.wait(timeout=10) == -signal.SIGTERM


def test_a_warm_started_reflow_run_fine_tunes_its_teachers_checkpoint_for_the_rest_of_the_budget(pusht_study):
    assert run_steps("flow_unet_reflow_warm", 20_000, {"rows": []}) == 5_000
    assert run_steps("flow_unet_reflow", 20_000, {"rows": []}) == 20_000
    pusht_study.reflow_pairs("flow_unet", 15_000).touch()  # drawn already: the command is built without drawing
    segments = [{"to_step": step, "wall_s": 10.0} for step in (5_000, 10_000, 15_000, 20_000)]
    write_result(pusht_study.results / "train_flow_unet.json", {"segments": segments})
    pairs = {
        "wall_s": 7.0,
        "command": "lerobot-flowpolicies-reflow-pairs --output=reflow_pairs_flow_unet_015000.safetensors",
    }
    write_result(pusht_study.results / "train_other.json", {"run": "other", "reflow_pairs": pairs})
    flags = pusht_study.trainer_command("flow_unet_reflow_warm", 5_000, 20_000)
    # the pairs drawn for another run and the teacher's 15,000 steps are this one's cost too
    recorded = json.loads((pusht_study.results / "train_flow_unet_reflow_warm.json").read_text())
    assert recorded["warm_start"] == {"run": "flow_unet", "steps": 15_000, "wall_s": 30.0}
    assert recorded["reflow_pairs"] == pairs | {"drawn_for": "other"} and recorded["wall_s"] == 7.0
    teacher = pusht_study.work / "flow_unet/checkpoints/015000/pretrained_model"
    assert f"--policy.pretrained_path={teacher}" in flags
    assert f"--policy.reflow_pairs_path={pusht_study.work / 'reflow_pairs_flow_unet_015000.safetensors'}" in flags
    assert {"--steps=5000", "--save_freq=1250", "--policy.num_inference_steps=1", "--seed=1000"} <= set(flags)
    pusht_study.reflow_pairs("flow_unet", 20_000).touch()
    cold = pusht_study.trainer_command("flow_unet_reflow", 20_000, 20_000)
    assert not any(flag.startswith("--policy.pretrained_path") for flag in cold)
    assert f"--policy.reflow_pairs_path={pusht_study.work / 'reflow_pairs_flow_unet_020000.safetensors'}" in cold


def test_a_reflow_run_of_diffusions_pairs_draws_them_from_the_shipped_ddpm_checkpoint_without_training_it(
    pusht_study,
):
    assert reflow_source("flow_unet_reflow_ddpm", 20_000) == ("diffusion", 20_000)
    assert reflow_source("flow_unet_reflow", 20_000) == ("flow_unet", 20_000)
    assert run_steps("flow_unet_reflow_ddpm", 20_000, {"rows": []}) == 20_000  # a cold student: the whole budget
    assert pusht_study.trained_checkpoint("diffusion", 20_000) == pusht_study.repo / "report/checkpoints/diffusion"
    drawn = []
    pusht_study.draw_reflow_pairs = lambda run, teacher, step: drawn.append((run, teacher, step))
    flags = pusht_study.trainer_command("flow_unet_reflow_ddpm", 20_000, 20_000)
    assert drawn == [("flow_unet_reflow_ddpm", "diffusion", 20_000)]
    pairs = pusht_study.work / "reflow_pairs_diffusion_020000.safetensors"
    assert f"--policy.reflow_pairs_path={pairs}" in flags and "--policy.type=flow_unet" in flags
    assert not any(flag.startswith("--policy.pretrained_path") for flag in flags)
    trained = [run for run, _, _ in planned(pusht_study, ["flow_unet_reflow_ddpm"])]
    assert trained == ["flow_unet_reflow_ddpm"]  # diffusion is not trained again


def test_an_extra_seed_run_repeats_its_run_with_its_seed_and_a_teacher_of_that_seed(pusht_study):
    assert SETTINGS["diffusion_seed1001_ddpm100"] == ("diffusion_seed1001", SETTINGS["diffusion_ddpm100"][1])
    assert "--seed=1001" in pusht_study.trainer_command("diffusion_seed1001", 20_000, 20_000)
    assert "--policy.type=diffusion" in pusht_study.trainer_command("diffusion_seed1001", 20_000, 20_000)
    # on 500 episodes: DDPM-100 and the one-call finalists of each seed, so that each pairs with its own seed's
    assert {"diffusion_seed1001_ddpm100", "flow_unet_seed1002_k1_chained0.75"} <= set(LARGE_EVAL)
    assert "flow_unet_seed1001_k10" not in LARGE_EVAL
    pusht_study.reflow_pairs("flow_unet_seed1002", 15_000).touch()
    flags = pusht_study.trainer_command("flow_unet_reflow_warm_seed1002", 5_000, 20_000)
    teacher = pusht_study.work / "flow_unet_seed1002/checkpoints/015000/pretrained_model"
    assert {"--seed=1002", f"--policy.pretrained_path={teacher}"} <= set(flags)
    assert run_steps("flow_unet_reflow_warm_seed1002", 20_000, {"rows": []}) == 5_000


@pytest.mark.parametrize(
    "policies,expected",
    [
        (
            ["flow_unet_reflow_warm_seed1001", "diffusion"],
            ["flow_unet_seed1001", "flow_unet_reflow_warm_seed1001", "diffusion"],
        ),
        (["flow_unet_reflow_warm", "flow_unet"], ["flow_unet", "flow_unet_reflow_warm"]),
    ],
)
def test_the_runner_trains_a_reflow_runs_teacher_before_it(pusht_study, policies, expected):
    calls = planned(pusht_study, policies)
    teachers = {"flow_unet": 15_000, "flow_unet_seed1001": 15_000}  # trained even where their results all exist
    assert calls == [(run, 5_000 if "warm" in run else 20_000, teachers.get(run)) for run in expected]


def test_a_warm_student_whose_pairs_exist_still_has_the_teacher_checkpoint_it_starts_from_trained_first(pusht_study):
    pusht_study.reflow_pairs("flow_unet", 15_000).touch()  # drawn, but the 15,000-step weights are gone
    assert planned(pusht_study, ["flow_unet_reflow_warm"]) == [
        ("flow_unet", 20_000, 15_000),
        ("flow_unet_reflow_warm", 5_000, None),
    ]


def test_the_study_stops_where_a_checkpoint_another_run_needs_is_gone_and_its_run_trained_past_it(pusht_study):
    pusht_study.checkpoint("flow_unet_ddpm_times", 20_000).mkdir(parents=True)  # but not the 15,000-step one
    pusht_study.evaluate_ready = lambda run, steps: pytest.fail("evaluated before the check")
    with pytest.raises(SystemExit, match="flow_unet_ddpm_times has no checkpoint at step 15000"):
        pusht_study.run(["consistency_unet_ddpm_times_from_teacher"], 20_000)


def test_a_teacher_whose_results_all_exist_is_trained_only_up_to_the_checkpoint_its_student_needs(
    pusht_study, monkeypatch
):
    cmd = [sys.executable, "-c", FAKE_TRAINER, str(pusht_study.work / "run"), "100,200,300", "0"]
    segments = []
    held = runner.paused

    @contextmanager
    def slow_after_evaluating(trainer, resume=True):  # a loaded machine: the runner lags behind its trainer
        with held(trainer, resume):
            yield
        time.sleep(0.5)

    monkeypatch.setattr(runner, "paused", slow_after_evaluating)
    pusht_study.trainer_command = lambda run, steps, budget: cmd
    pusht_study.record_segment = lambda run, from_step, to_step, wall, cmd: segments.append((from_step, to_step))
    pusht_study.evaluate_ready = lambda run, steps: (pusht_study.work / "run" / f"seen_{segments[-1][1]}").touch()
    pusht_study.needs_training = lambda run, steps: False
    pusht_study.train_and_evaluate("run", 300, 300, teacher_step=200)
    assert segments == [(0, 100), (100, 200)]  # stopped (not failed) with its checkpoint at 200 saved
    assert pusht_study.saved_step("run") == 200


def test_a_run_built_on_other_study_runs_names_their_final_checkpoints_and_has_them_trained_first(pusht_study):
    """consistency_unet_ddpm_times: teacher flow_unet_ddpm_times (20,000 steps), first weights its warm student
    (5,000 steps, itself from that teacher's 15,000): on a machine without them, the teacher is trained to its end,
    then the student, then the run; where both exist, the run alone."""
    flags = pusht_study.trainer_command("consistency_unet_ddpm_times", 2_000, 20_000)
    teacher = pusht_study.checkpoint("flow_unet_ddpm_times", 20_000)
    student = pusht_study.checkpoint("flow_unet_reflow_warm_ddpm_times", 5_000)
    assert {f"--policy.teacher_path={teacher}", f"--policy.student_init_path={student}", "--steps=2000"} <= set(flags)
    seeded = pusht_study.trainer_command("consistency_unet_ddpm_times_seed1001", 2_000, 20_000)  # runs of its seed
    assert {
        f"--policy.teacher_path={pusht_study.checkpoint('flow_unet_ddpm_times_seed1001', 20_000)}",
        f"--policy.student_init_path={pusht_study.checkpoint('flow_unet_reflow_warm_ddpm_times_seed1001', 5_000)}",
        "--seed=1001",
    } <= set(seeded)
    assert run_steps("consistency_unet_ddpm_times_seed1001", 20_000, {"rows": []}) == 2_000
    within_budget = pusht_study.trainer_command("consistency_unet_ddpm_times_equal_budget", 2_000, 20_000)
    assert {
        f"--policy.teacher_path={pusht_study.checkpoint('flow_unet_ddpm_times', 15_000)}",
        f"--policy.student_init_path={pusht_study.checkpoint('flow_unet_reflow_warm_ddpm_times_steps3000', 3_000)}",
    } <= set(within_budget)
    from_teacher = pusht_study.trainer_command("consistency_unet_ddpm_times_from_teacher", 5_000, 20_000)
    assert f"--policy.teacher_path={pusht_study.checkpoint('flow_unet_ddpm_times', 15_000)}" in from_teacher
    assert not any(flag.startswith("--policy.student_init_path") for flag in from_teacher)  # the teacher's weights
    assert run_steps("consistency_unet_ddpm_times_from_teacher", 20_000, {"rows": []}) == 5_000
    split = pusht_study.trainer_command("consistency_unet_ddpm_times_from_teacher10000", 10_000, 20_000)
    assert f"--policy.teacher_path={pusht_study.checkpoint('flow_unet_ddpm_times', 10_000)}" in split
    assert run_steps("consistency_unet_ddpm_times_from_teacher10000", 20_000, {"rows": []}) == 10_000
    assert planned(pusht_study, ["consistency_unet_ddpm_times"]) == [
        ("flow_unet_ddpm_times", 20_000, 20_000),
        ("flow_unet_reflow_warm_ddpm_times", 5_000, 5_000),
        ("consistency_unet_ddpm_times", 2_000, None),
    ]
    teacher.mkdir(parents=True)
    student.mkdir(parents=True)
    assert planned(pusht_study, ["consistency_unet_ddpm_times"]) == [("consistency_unet_ddpm_times", 2_000, None)]


def test_a_config_naming_no_study_run_or_a_run_built_on_it_is_refused(monkeypatch):
    monkeypatch.setitem(settings.TRAININGS, "bad", ("consistency_unet", {"teacher_path": "{flow_unet_ddpm_time}"}))
    with pytest.raises(ValueError, match="no run flow_unet_ddpm_time"):
        settings.study_inputs("bad")
    monkeypatch.setitem(settings.TRAININGS, "a", ("consistency_unet", {"teacher_path": "{b}"}))
    monkeypatch.setitem(settings.TRAININGS, "b", ("consistency_unet", {"teacher_path": "{c@500}"}))
    monkeypatch.setitem(settings.TRAININGS, "c", ("consistency_unet", {"student_init_path": "{a}"}))
    with pytest.raises(ValueError, match="c's config names a, which is built on c"):
        settings.check_chain("a")
    settings.check_chain("consistency_unet_ddpm_times_equal_budget")  # a chain without a loop


def test_a_reflow_teacher_is_the_shipped_copy_of_its_runs_final_checkpoint_where_the_studys_own_is_gone(pusht_study):
    shipped = pusht_study.repo / "report/checkpoints/flow_unet"  # flow_unet, seed 1000, its final step 20,000
    assert pusht_study.trained_checkpoint("flow_unet", 20_000) == shipped
    for teacher, step in [("flow_unet", 15_000), ("flow_unet_seed1001", 20_000)]:  # not what was shipped
        assert pusht_study.trained_checkpoint(teacher, step) == pusht_study.checkpoint(teacher, step)
    assert [run for run, _, _ in planned(pusht_study, ["flow_unet_reflow"])] == ["flow_unet_reflow"]  # not its teacher
    own = pusht_study.checkpoint("flow_unet", 20_000)
    own.mkdir(parents=True)
    assert pusht_study.trained_checkpoint("flow_unet", 20_000) == own


def test_a_sampling_setting_added_after_training_is_evaluated_from_the_shipped_checkpoint_as_trained(
    pusht_study, monkeypatch
):
    chained = "flow_unet_reflow_warm_k1_temperature0.5_chained0.5"
    assert chained in FINAL_ONLY and evaluation_points(chained, 5_000) == [(5_000, 100)]
    # a setting of any episode-sampling option, whatever its name, and no training option
    assert {"flow_unet_k1_correlated1", "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08"} <= set(
        FINAL_ONLY
    )
    assert not {"flow_unet_k1", "flow_unet_reflow_warm_k1_temperature0.5", "ofp_unet_k1"} & set(FINAL_ONLY)
    # the options are ChainedSamplingConfig's own fields, every one of them
    added = {f.name for f in dataclasses.fields(ChainedSamplingConfig)} - {
        f.name for f in dataclasses.fields(GenerativeUnetConfig)
    }
    assert set(EPISODE_SAMPLING_OPTIONS) == added
    for setting in settings_of("flow_unet_reflow_warm"):  # every result of the curve exists
        for step, n in evaluation_points(setting, 5_000):
            if setting not in FINAL_ONLY:
                write_result(pusht_study.result_path(setting, step, n), {})
    assert pusht_study.results_missing("flow_unet_reflow_warm", 5_000)
    assert not pusht_study.needs_training("flow_unet_reflow_warm", 5_000)  # the shipped copy is evaluated
    assert pusht_study.needs_training("flow_unet_reflow", 20_000)  # nothing of it is shipped
    commands, run = [], runner.subprocess.run
    monkeypatch.setattr(
        runner.subprocess,
        "run",
        lambda cmd, **kw: commands.append(cmd) if "--env.type=pusht" in cmd else run(cmd, **kw),
    )
    outcome = {"successes": [True], "max_rewards": [1.0], "sum_rewards": [9.0], "pc_success": 100.0}
    monkeypatch.setattr(runner, "read_eval_result", lambda out: outcome | {"avg_max_reward": 1.0, "video_paths": []})
    pusht_study.result_path("flow_unet_reflow_warm_k1", 5_000, 100).unlink()
    pusht_study.evaluate("flow_unet_reflow_warm_k1", 5_000, 100, final=False)
    shipped = pusht_study.repo / "report/checkpoints/flow_unet_reflow_warm"
    assert f"--policy.path={shipped}" in commands[0]
    # its config evaluates at temperature 0.5, chained, restarted after a stall, by default; this setting is the
    # student as trained
    assert {
        "--policy.num_inference_steps=1",
        "--policy.sampling_temperature=1.0",
        "--policy.chain_time=0.0",
        "--policy.stall_distance=0.0",
    } <= set(commands[0])
    recorded = json.loads(pusht_study.result_path("flow_unet_reflow_warm_k1", 5_000, 100).read_text())
    assert "--policy.path=report/checkpoints/flow_unet_reflow_warm " in recorded["command"]


def test_a_checkpoint_trained_before_a_field_existed_reads_as_trained_with_it_at_its_default():
    """In a fresh process, as the runner evaluates: the shipped flow_unet's train config predates chain_time."""
    repo = Path(__file__).parents[1]
    assert "chain_time" not in (repo / "report/checkpoints/flow_unet/train_config.json").read_text()
    code = (
        "from lerobot_flowpolicies.study.evaluation import trained_policy_fields; "
        "print(trained_policy_fields('report/checkpoints/flow_unet')['chain_time'])"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=repo, capture_output=True, text=True, check=True)
    assert out.stdout.split()[-1] == "0.0"


def test_a_warm_started_run_inherits_the_teachers_recorded_cost_up_to_its_checkpoint(pusht_study):
    pusht_study.results.mkdir()
    segments = [{"from_step": a, "to_step": a + 5000, "wall_s": 100.0 + a / 1000} for a in range(0, 20_000, 5000)]
    (pusht_study.results / "train_flow_unet.json").write_text(json.dumps({"segments": segments}))
    cost = pusht_study.teacher_cost("flow_unet", 15_000)
    assert cost == {"run": "flow_unet", "steps": 15_000, "wall_s": 100.0 + 105.0 + 110.0}


def test_large_eval_settings_are_evaluated_on_500_episodes_after_every_100_episode_point(pusht_study):
    calls = []
    pusht_study.evaluate = lambda *args, **kwargs: calls.append((*args, kwargs["final"]))
    pusht_study.evaluate_ready("flow_unet", 20_000)
    large = [(setting, step, n) for setting, step, n, _ in calls if n == 500]
    assert large == [(s, 20_000, 500) for s in settings_of("flow_unet") if s in LARGE_EVAL]
    assert all(n == 500 for _, _, n, _ in calls[-len(large) :])
    assert {(step, n) for _, step, n, _ in calls} == {(5_000, 50), (10_000, 50), (20_000, 100), (20_000, 500)}
    assert [final for _, _, n, final in calls if n == 500] == [False] * len(large)  # no GIFs from the re-evaluation
    assert pusht_study.result_path("flow_unet_k1", 20_000, 500).name == "episodes500_step_020000.json"
    assert pusht_study.result_path("flow_unet_k1", 20_000, 100).name == "step_020000.json"


def test_the_500_episode_table_pairs_each_setting_with_ddpm100_by_env_seed(tmp_path):
    reference = {"step": 20_000, "n_episodes": 4, "successes": [True, True, False, False], "avg_max_reward": 0.9}
    one_step = {"step": 5_000, "n_episodes": 4, "successes": [True, False, True, True], "avg_max_reward": 0.8}
    reference["max_rewards"], one_step["max_rewards"] = [1.0, 1.0, 0.95, 0.4], [1.0, 0.9, 1.0, 1.0]
    reference["training_run"], one_step["training_run"] = "diffusion", "flow_unet_reflow_warm"
    rows = large_eval_table({"diffusion_ddpm100": reference, "flow_unet_reflow_warm_k1": one_step}, tmp_path)
    # of DDPM-100's two failures one ended just short (0.95 >= 0.9), one far off (0.4 < 0.5)
    assert rows[2] == "| diffusion_ddpm100 | 100 | 20000 | 50.0 (29.8-70.2) | 0.900 | 1 | 1 | | | | | |"
    # shared seeds 4, both succeed on 1, only the one-step policy on 2, only DDPM-100 on 1: p = 1.0
    assert (
        rows[3] == "| flow_unet_reflow_warm_k1 | 1 | 5000 | 75.0 (47.7-85.3) | 0.800 | 1 | 0 | 4 | 1 | 2 | 1 | 1.000 |"
    )
    # another training seed's setting is paired with DDPM-100 of that seed, and left unpaired without it
    seeded = {"diffusion_ddpm100": reference, "flow_unet_seed1001_k10": one_step | {"training_run": "flow_unet"}}
    assert large_eval_table(seeded, tmp_path)[3].endswith("| 1 | 0 | | | | | |")
    seeded["diffusion_seed1001_ddpm100"] = reference | {"successes": [False, False, True, True]}
    assert large_eval_table(seeded, tmp_path)[3].endswith("| 4 | 2 | 1 | 0 | 1.000 |")
    plot_nfe({"diffusion_ddpm100": reference, "flow_unet_reflow_warm_k1": one_step}, tmp_path / "nfe.png")
    assert (tmp_path / "nfe.png").stat().st_size > 0


def test_a_setting_chosen_on_the_screen_is_compared_on_the_env_seeds_the_screen_did_not_use():
    def result(screen: bool, rest: list[bool], rewards: list[float]) -> dict:
        n = SCREEN_EPISODES + len(rest)
        return {
            "n_episodes": n,
            "env_seeds": [100_000, 100_000 + n - 1],
            "successes": [screen] * SCREEN_EPISODES + rest,
            "max_rewards": [1.0 if screen else 0.0] * SCREEN_EPISODES + rewards,
        }

    results = {  # the chosen setting wins every screening episode; on the rest it is level with what it changes
        "diffusion_ddpm100": result(False, [True, True, True, False], [1.0, 1.0, 1.0, 0.2]),
        "flow_unet_k1": result(False, [True, False, False, False], [1.0, 0.95, 0.3, 0.6]),
        "flow_unet_k1_chained0.75": result(True, [False, True, False, False], [0.8, 1.0, 0.4, 0.92]),
    }
    rows = held_out_table(results)
    assert rows[2] == "| diffusion_ddpm100 |  | 100100-100103 | 75.0 (47.7-85.3) | 0.800 | 0 | 1 | | | | | | |"
    assert rows[3] == (
        "| flow_unet_k1_chained0.75 | flow_unet_k1 | 100100-100103 | 25.0 (14.7-52.3) | 0.780 | 1 | 1 "
        "| 1 | 1 | 1.000 | 0 | 2 | 0.500 |"
    )
    # another training seed's setting is paired with DDPM-100 of that seed, and left unpaired without it
    finalist = "flow_unet_seed1001_k1_chained0.75_stall0.08_stallcandidates16"
    seeded = {
        "diffusion_ddpm100": results["diffusion_ddpm100"],
        "flow_unet_seed1001_k1_chained0.75": results["flow_unet_k1"],
        finalist: results["flow_unet_k1_chained0.75"],
    }
    row = "| 1 | 1 | 1.000 | {} |"
    assert held_out_table(seeded)[3].endswith(row.format("| |"))
    seeded["diffusion_seed1001_ddpm100"] = result(False, [False, True, False, False], [0.0, 1.0, 0.0, 0.0])
    assert held_out_table(seeded)[3].endswith(row.format("0 | 0 | 1.000"))


def test_the_far_off_overlap_table_counts_env_seeds_far_off_with_both_against_independent_failures():
    def result(max_rewards: list[float]) -> dict:
        return {"n_episodes": len(max_rewards), "max_rewards": max_rewards}

    results = {
        "a": result([0.1, 0.2, 0.9, 1.0]),  # far off on env seeds 0 and 1
        "b": result([0.3, 1.0, 0.4, 1.0]),  # 0 and 2: one shared with a, where 2 * 2 / 4 = 1 were expected
        "c": result([1.0, 0.0]),  # 1, of the first 2 env seeds alone: a has 2 there, 2 * 1 / 2 = 1 expected
        "d": result([0.0]),  # not in `settings`
    }
    rows = far_off_overlap_table(results, settings=("a", "b", "missing", "c"))
    assert rows[0] == "| | setting | far off | 1 | 2 | 3 |"
    assert rows[2:] == [
        "| 1 | a | 2 |  | 1 (1.0) | 1 (1.0) |",
        "| 2 | b | 2 | 1 (1.0) |  | 0 (0.5) |",
        "| 3 | c | 1 | 1 (1.0) | 0 (0.5) |  |",
    ]


def test_the_seed_table_gives_each_seeds_final_100_episode_result_and_their_spread():
    def result(wins: int, n: int = 100) -> dict:
        return {
            "n_episodes": n,
            "successes": [True] * wins + [False] * (n - wins),
            "max_rewards": [1.0] * wins + [0.8] * (n - wins),
            "avg_max_reward": 0.9,
        }

    finals = {
        "diffusion_ddpm100": result(40),
        "diffusion_seed1001_ddpm100": result(50),
        "diffusion_seed1002_ddpm100": result(30, n=50),  # its run's 50-episode point: not final yet
        "flow_unet_k10": result(60),
    }
    finals["flow_unet_seed1001_k10"] = result(60) | {
        "successes": [False] * 40 + [True] * 60,
        "max_rewards": [0.8] * 40 + [1.0] * 60,
    }
    rows = seed_table(finals)
    assert rows[2] == "| diffusion_ddpm100 | 40, 0.900 | 50, 0.900 |  | 2 | 45.0 ± 7.1 |  |  |  |"
    # paired with DDPM-100 of its seed: 20/0 and 50/40 episodes only one of the two succeeds on; 70 against 40
    # (seed 1002: "–", neither has its final result); max reward +0.2 on 70 of the 200 episodes, -0.2 on 40:
    # mean 0.030, sd 0.1456, half-width t(0.975, 199) = 1.972 x 0.1456 / sqrt(200) = 0.020
    assert rows[3] == (
        "| flow_unet_k10 | 60, 0.900 | 60, 0.900 |  | 2 | 60.0 ± 0.0 | 20/0, 50/40, – | 0.005 "
        "| +0.030 (+0.010 to +0.050) |"
    )
    # the same table on another number of episodes takes those results alone, 400 (the held out) to 0.1 point
    assert seed_table(finals, n_episodes=50)[2] == "| diffusion_ddpm100 |  |  | 60, 0.900 | 1 |  |  |  |  |"
    held_out = {"diffusion_seed1001_ddpm100": result(215, n=400), "flow_unet_seed1001_k10": result(216, n=400)}
    assert seed_table(held_out, n_episodes=400)[2] == "| diffusion_ddpm100 |  | 53.8, 0.900 |  | 1 |  |  |  |  |"
    assert seed_table(held_out, n_episodes=400)[3] == (
        "| flow_unet_k10 |  | 54.0, 0.900 |  | 1 |  | –, 1/0, – | 1.000 | +0.000 (-0.000 to +0.001) |"
    )


def test_the_exporter_refuses_a_checkpoint_whose_losses_differ_and_names_both_machines(tmp_path):
    export = load_script("export_checkpoint")
    line = "step:{} smpl:1 ep:1 epch:0.01 loss:{} grdn:1.0 lr:1.0e-04 updt_s:0.100 data_s:0.001"
    committed = {"segments": [{"machine": "CPU A, 2 CPU cores, no GPU"}], "train_log": [{"loss": 0.5}, {"loss": 0.25}]}
    (tmp_path / "train_run.json").write_text(json.dumps(committed))
    (tmp_path / "run.log").write_text(f"{line.format(200, 0.5)}\n{line.format(400, 0.25)}\n")
    export.check_logged_losses(tmp_path / "train_run.json", tmp_path / "run.log")  # equal: accepted
    (tmp_path / "run.log").write_text(f"{line.format(200, 0.5)}\n{line.format(400, 0.251)}\n")
    with pytest.raises(
        SystemExit, match=r"logged loss 1 is 0.251, the committed run's 0.25 \(committed run trained on: CPU A"
    ) as e:
        export.check_logged_losses(tmp_path / "train_run.json", tmp_path / "run.log")
    assert "this machine: " in str(e.value) and "another CPU model" in str(e.value)


def test_a_gallery_row_labels_each_rollout_with_its_seed_outcome_and_max_reward():
    result = {
        "gifs": ["report/gifs/s_seed100000.gif", "report/gifs/s_seed100001.gif"],
        "env_seeds": [100000, 100099],
        "successes": [True, False, True],
        "max_rewards": [1.0, 0.634, 1.0],
    }
    assert gif_row("s", result) == (
        "| s | ![](gifs/s_seed100000.gif)<br>100000: success, max reward 1.00 "
        "| ![](gifs/s_seed100001.gif)<br>100001: failure, max reward 0.63 |"
    )


def test_a_distilled_run_counts_the_training_of_the_runs_it_builds_on(tmp_path):
    """dmd_unet builds on the flow_unet teacher and the warm student, whose own 15,000 teacher steps are the
    teacher's: counted once. ofp_unet builds on the warm student alone, so on its 15,000 teacher steps too; the
    consistency student of the diffusion teacher on diffusion's 20,000 steps and the warm student's 20,000."""
    warm_start = {"run": "flow_unet", "steps": 15_000, "wall_s": 45.0}
    runs = {
        "flow_unet": {"steps_done": 20_000, "wall_s": 60.0},
        "diffusion": {"steps_done": 20_000, "wall_s": 70.0},
        "flow_unet_reflow_warm": {"steps_done": 5_000, "wall_s": 20.0, "warm_start": warm_start},
        "dmd_unet": {"steps_done": 2_000, "wall_s": 10.0},
    }
    for run, info in runs.items():
        (tmp_path / f"train_{run}.json").write_text(json.dumps(info))
    assert inherited(tmp_path, "dmd_unet") == {"steps": 25_000, "wall_s": 80.0}
    assert inherited(tmp_path, "flow_unet_reflow_warm") == {"steps": 15_000, "wall_s": 45.0}
    assert inherited(tmp_path, "ofp_unet") == {"steps": 20_000, "wall_s": 65.0}
    assert inherited(tmp_path, "consistency_unet_ddpm") == {"steps": 40_000, "wall_s": 135.0}
    # the same chain of the study's own runs, named as "{<run>}"; "{<run>@<step>}" counts that run up to that step
    ddpm_times_warm_start = {"run": "flow_unet_ddpm_times", "steps": 15_000, "wall_s": 40.0}
    segments = [
        {"to_step": 10_000, "wall_s": 25.0},
        {"to_step": 15_000, "wall_s": 15.0},
        {"to_step": 20_000, "wall_s": 15.0},
    ]
    (tmp_path / "train_flow_unet_ddpm_times.json").write_text(
        json.dumps({"steps_done": 20_000, "wall_s": 55.0, "segments": segments})
    )
    (tmp_path / "train_flow_unet_reflow_warm_ddpm_times.json").write_text(
        json.dumps({"steps_done": 5_000, "wall_s": 15.0, "warm_start": ddpm_times_warm_start})
    )
    assert inherited(tmp_path, "consistency_unet_ddpm_times") == {"steps": 25_000, "wall_s": 70.0}
    (tmp_path / "train_flow_unet_reflow_warm_ddpm_times_steps3000.json").write_text(
        json.dumps({"steps_done": 3_000, "wall_s": 9.0, "warm_start": ddpm_times_warm_start})
    )
    assert inherited(tmp_path, "consistency_unet_ddpm_times_equal_budget") == {"steps": 18_000, "wall_s": 49.0}
    # started from its teacher's weights: the teacher up to its checkpoint is all it inherits
    assert inherited(tmp_path, "consistency_unet_ddpm_times_from_teacher") == {"steps": 15_000, "wall_s": 40.0}
    assert inherited(tmp_path, "consistency_unet_ddpm_times_from_teacher10000") == {"steps": 10_000, "wall_s": 25.0}


def test_a_run_counts_a_warm_started_checkpoint_along_its_training_and_a_chain_of_runs_in_full(tmp_path, monkeypatch):
    """A checkpoint along a warm-started reflow run's training carries its pairs and its teacher's steps; a run
    that builds on a distilled run also counts what that one builds on (the consistency student's 27,000)."""
    warm_start = {"run": "flow_unet_ddpm_times", "steps": 15_000, "wall_s": 40.0}
    runs = {
        "flow_unet_ddpm_times": {"steps_done": 20_000, "wall_s": 55.0, "segments": []},
        "flow_unet_reflow_warm_ddpm_times": {
            "steps_done": 5_000,
            "wall_s": 18.0,
            "segments": [{"to_step": 2_500, "wall_s": 7.0}, {"to_step": 5_000, "wall_s": 8.0}],
            "reflow_pairs": {"wall_s": 3.0},
            "warm_start": warm_start,
        },
        "consistency_unet_ddpm_times": {"steps_done": 2_000, "wall_s": 6.0},
    }
    for run, info in runs.items():
        (tmp_path / f"train_{run}.json").write_text(json.dumps(info))
    monkeypatch.setitem(
        settings.TRAININGS, "along", ("consistency_unet", {"teacher_path": "{flow_unet_reflow_warm_ddpm_times@2500}"})
    )
    assert inherited(tmp_path, "along") == {"steps": 17_500, "wall_s": 50.0}
    monkeypatch.setitem(
        settings.TRAININGS, "deep", ("consistency_unet", {"teacher_path": "{consistency_unet_ddpm_times}"})
    )
    assert inherited(tmp_path, "deep") == {"steps": 27_000, "wall_s": 79.0}


def test_the_runner_trains_each_missing_checkpoint_down_a_chain_of_runs_first(pusht_study, monkeypatch):
    """A run distilled from the within-budget consistency student, on a machine with none of the chain: that
    student's teacher and first weights (and the first weights' reflow teacher) are trained first, each told the
    checkpoint the next one needs."""
    source = "{consistency_unet_ddpm_times_equal_budget}"
    monkeypatch.setitem(settings.TRAININGS, "deep", ("consistency_unet", {"teacher_path": source}))
    monkeypatch.setitem(settings.SETTINGS, "deep_k1", ("deep", {}))
    assert planned(pusht_study, ["deep"]) == [
        ("flow_unet_ddpm_times", 20_000, 15_000),
        ("flow_unet_reflow_warm_ddpm_times_steps3000", 3_000, 3_000),
        ("consistency_unet_ddpm_times_equal_budget", 2_000, 2_000),
        ("deep", 20_000, None),
    ]


def test_a_run_named_by_its_final_checkpoint_takes_its_steps_from_the_studys_benchmark(pusht_study, monkeypatch):
    """An equal-wall-time run's last step comes from the benchmark's step times: its checkpoint there is the
    teacher of a run that names it; without those times the command is refused, not built on a wrong step."""
    monkeypatch.setitem(
        settings.TRAININGS, "wall", ("consistency_unet", {"teacher_path": "{meanflow_unet_equal_wall}"})
    )
    with pytest.raises(ValueError, match="benchmark_policies"):
        pusht_study.trainer_command("wall", 2_000, 20_000)
    rows = [{"setting": "diffusion_ddpm100", "train_step_s": 0.2}, {"setting": "meanflow_unet_k1", "train_step_s": 0.4}]
    pusht_study.benchmark = {"rows": rows}
    flags = pusht_study.trainer_command("wall", 2_000, 20_000)
    assert f"--policy.teacher_path={pusht_study.checkpoint('meanflow_unet_equal_wall', 10_000)}" in flags


def test_the_benchmark_times_the_chunks_drawn_right_after_a_stall_with_all_their_candidates():
    """stalled_chunk_latencies: an observation held, every chunk after the episode's first restarts on
    `stall_candidates` rows in one UNet call, and only those calls are timed (after 5 warm-up chunks)."""
    policy = tiny_policy("flow_unet", num_inference_steps=1, chain_time=0.25, stall_distance=0.5, stall_candidates=4)
    rows = []
    policy.diffusion.unet.register_forward_hook(lambda module, args, output: rows.append(args[0].shape[0]))
    obs = {key: value[:, -1] for key, value in fork_batch(1).items() if key.startswith("observation.")}
    with torch.no_grad():
        latencies = stalled_chunk_latencies(policy, obs, 3)
    assert len(latencies) == 3 and min(latencies) > 0
    assert rows == [1] + [4] * 8
