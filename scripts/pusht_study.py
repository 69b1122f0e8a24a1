"""The Push-T study, resumable: train every policy on the same budget, evaluate every setting, write results.

    python scripts/pusht_study.py [--policies diffusion regression_unet ...] [--steps 20000]

Training runs `python -m lerobot_flowpolicies.study.train` (lerobot-train fed from memory) on
configs/pusht_keypoints_cpu.json, checkpoints under outputs/pusht_study/ (not committed). A run cut off
resumes from its last checkpoint (`--resume=true`); each checkpoint's training segment (steps, wall time)
is recorded in report/results/pusht/train_<run>.json as soon as it is saved. Each setting is evaluated with
lerobot-eval at 25% and 50% of the budget (50 episodes) and at 100% (100 episodes), on the same env seeds for
all, as soon as that checkpoint exists, with the trainer paused meanwhile; its result (per-episode outcomes,
command, git revision, machine) is written to report/results/pusht/<setting>/step_<N>.json, and the final
evaluation's first two rollouts to report/gifs/. The settings of `settings.LARGE_EVAL` are evaluated once
more at their final checkpoint on 500 episodes (episodes500_step_<N>.json). Whatever exists is skipped.
`touch outputs/pusht_study/PAUSE` pauses training (not counted in its wall time) until the file is removed.

The runner writes files and commits nothing; commit its results afterwards, e.g.
`git add report/results report/gifs && git commit -m "Push-T study: ..."`.

Every run trains with seed 1000; those of `settings.SEEDED` are repeated with the seeds of
`settings.EXTRA_SEEDS` (runs and settings named `<run>_seed<seed>...`). Reflow draws its fixed pairs
(`lerobot-flowpolicies-reflow-pairs`, timed as part of its training) from a checkpoint of the flow_unet run of
its seed (`settings.REFLOW_TEACHER_FRACTION`), which is not in git: where neither exists, that run is trained
first (a recorded cost and results are kept). A warm-started reflow run
also starts from that checkpoint's weights and trains for the rest of the budget; the teacher's training up to
that checkpoint is recorded with it. An equal-wall-time run (`settings.EQUAL_WALL`) trains for the steps that
report/results/benchmark_cpu.json's step times give it.
"""

import argparse
import json
import shutil
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from lerobot_flowpolicies.study import settings
from lerobot_flowpolicies.study.machine import describe_machine, git_revision
from lerobot_flowpolicies.study.media import video_to_gif
from lerobot_flowpolicies.study.settings import (
    LARGE_EVAL,
    LARGE_EVAL_EPISODES,
    LARGE_EVAL_PREFIX,
    SETTINGS,
    TRAININGS,
    policy_flags,
    reflow_source,
    run_steps,
    training_seed,
)
from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "report/results/pusht"
GIFS = REPO / "report/gifs"
WORK = REPO / "outputs/pusht_study"
PAUSE = WORK / "PAUSE"
DATASET = json.loads((REPO / "configs/pusht_keypoints_cpu.json").read_text())["dataset"]["repo_id"]
EVAL_SEED = 100_000
BIN = Path(sys.executable).parent
MACHINE = describe_machine()
POLL_S = 10  # seconds between the runner's looks for a new checkpoint and for the PAUSE file
PAUSE_POLL_S = 5  # seconds between its looks for the PAUSE file's removal


def write_result(path: Path, data: dict) -> None:
    """Write `data` as JSON to `path`, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))


def checkpoint(run: str, step: int) -> Path:
    return settings.checkpoint(WORK, run, step)


def reflow_pairs(teacher: str, step: int) -> Path:
    """The reflow pairs table drawn from the checkpoint of the run `teacher` at `step`."""
    return WORK / f"reflow_pairs_{teacher}_{step:06d}.safetensors"


def result_path(setting: str, step: int, n_episodes: int) -> Path:
    prefix = LARGE_EVAL_PREFIX if n_episodes == LARGE_EVAL_EPISODES else ""
    return RESULTS / setting / f"{prefix}step_{step:06d}.json"


def saved_step(run: str) -> int:
    """The step of the run's last complete checkpoint (lerobot-train re-links `last` after saving), or 0."""
    last = WORK / run / "checkpoints" / "last"
    return int(last.resolve().name) if last.is_dir() else 0


def record_segment(run: str, from_step: int, to_step: int, wall: float, cmd: list[str]) -> None:
    """Append the training segment (from_step, to_step] with its wall time (eval pauses excluded) to
    report/results/pusht/train_<run>.json, so that a run cut off and resumed keeps its cost."""
    info_path = RESULTS / f"train_{run}.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {"run": run, "segments": []}
    if to_step <= info.get("steps_done", 0):  # retrained (as a reflow teacher): keep the first run's cost
        return
    log = parse_train_log((WORK / f"{run}.log").read_text())
    logged = [r for r in log if from_step < r["step"] <= to_step]
    info["segments"].append(
        {
            "from_step": from_step,
            "to_step": to_step,
            "wall_s": wall,
            "command": " ".join(cmd),
            # median over log intervals: robust to an interval that held a pause (SIGSTOP)
            "logged_step_s": statistics.median(r["update_s"] + r["data_s"] for r in logged),
            "git_revision": git_revision(REPO),
            "machine": MACHINE,
        }
    )
    done = sum(s["to_step"] - s["from_step"] for s in info["segments"])
    info["steps_done"] = done
    info["wall_s"] = sum(s["wall_s"] for s in info["segments"]) + info.get("reflow_pairs", {}).get("wall_s", 0)
    info["steps_per_s"] = done / info["wall_s"]
    info["logged_steps_per_s"] = done / sum(
        s["logged_step_s"] * (s["to_step"] - s["from_step"]) for s in info["segments"]
    )
    info["train_log"] = log
    write_result(info_path, info)


def draw_reflow_pairs(run: str, teacher: str, step: int) -> None:
    """Draw the reflow pairs table of `run` from the checkpoint of the run `teacher` at `step`, and record its
    wall time as part of `run`'s training cost (report/results/pusht/train_<run>.json)."""
    pairs_path = reflow_pairs(teacher, step)
    cmd = [
        str(BIN / "lerobot-flowpolicies-reflow-pairs"),
        f"--teacher={checkpoint(teacher, step)}",
        f"--repo-id={DATASET}",
        f"--output={pairs_path}",
    ]
    print(f"[study] drawing reflow pairs: {' '.join(cmd)}", flush=True)
    start = time.perf_counter()
    with open(pairs_path.with_suffix(".log"), "w") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    wall = time.perf_counter() - start
    pairs = {
        "teacher_step": step,
        "wall_s": wall,
        "command": " ".join(cmd),
        "git_revision": git_revision(REPO),
        "machine": MACHINE,
    }
    info = {"run": run, "segments": [], "wall_s": wall, "reflow_pairs": pairs}
    if settings.warm_started(run):
        info["warm_start"] = teacher_cost(teacher, step)
    write_result(RESULTS / f"train_{run}.json", info)


def teacher_cost(teacher: str, step: int) -> dict:
    """The run `teacher`'s recorded training up to `step`: the part of the budget a warm-started student
    inherits."""
    info = json.loads((RESULTS / f"train_{teacher}.json").read_text())
    segments = [s for s in info["segments"] if s["to_step"] <= step]
    return {"run": teacher, "steps": step, "wall_s": sum(s["wall_s"] for s in segments)}


def uses_reflow_pairs(run: str) -> bool:
    """Whether `run` trains on the reflow pairs table drawn from the teacher's final checkpoint."""
    return "{pairs}" in TRAININGS[run][1].values()


def settings_of(run: str) -> list[str]:
    """The evaluated settings of the training run `run`."""
    return [setting for setting, (r, _) in SETTINGS.items() if r == run]


@contextmanager
def paused(trainer: subprocess.Popen) -> Iterator[None]:
    """Hold the trainer stopped (SIGSTOP) for the block, and continue it (SIGCONT) however the block ends."""
    trainer.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        trainer.send_signal(signal.SIGCONT)


def hold_while_pause_requested(trainer: subprocess.Popen) -> float:
    """Hold the trainer stopped while outputs/pusht_study/PAUSE exists; returns the seconds it was held."""
    if not PAUSE.exists():
        return 0.0
    print(f"[study] paused while {PAUSE} exists", flush=True)
    start = time.perf_counter()
    with paused(trainer):
        while PAUSE.exists():
            time.sleep(PAUSE_POLL_S)
    held = time.perf_counter() - start
    print(f"[study] resumed after {held:.0f} s", flush=True)
    return held


def evaluation_points(setting: str, steps: int) -> list[tuple[int, int]]:
    """(step, n_episodes): 50 episodes at 25% and 50% of the run's steps, 100 at the end, and for a
    `LARGE_EVAL` setting 500 more at the end."""
    large = [(steps, LARGE_EVAL_EPISODES)] if setting in LARGE_EVAL else []
    return [(steps // 4, 50), (steps // 2, 50), (steps, 100), *large]


def results_missing(run: str, steps: int) -> bool:
    return any(
        not result_path(setting, step, n).exists()
        for setting in settings_of(run)
        for step, n in evaluation_points(setting, steps)
    )


def evaluate_ready(run: str, steps: int) -> None:
    """Evaluate every setting of `run` at each evaluation point whose checkpoint exists and result does not,
    the 100-episode points of all settings before any 500-episode one."""
    points = [(step, n, setting) for setting in settings_of(run) for step, n in evaluation_points(setting, steps)]
    for step, n_episodes, setting in sorted(points, key=lambda p: (p[1] == LARGE_EVAL_EPISODES, p[0])):
        evaluate(setting, step, n_episodes, final=step == steps and n_episodes != LARGE_EVAL_EPISODES)


def trainer_command(run: str, steps: int, budget: int) -> list[str]:
    """The study trainer's command for `run`: resume from its last checkpoint, or else start afresh in an
    emptied output folder, first drawing the reflow pairs if the run trains on them and they are missing."""
    out = WORK / run
    if saved_step(run):
        return [
            sys.executable,
            "-m",
            "lerobot_flowpolicies.study.train",
            "--resume=true",
            f"--config_path={out / 'checkpoints/last/pretrained_model/train_config.json'}",
        ]
    shutil.rmtree(out, ignore_errors=True)
    (WORK / f"{run}.log").unlink(missing_ok=True)  # the log of the run this one replaces
    fill = {}
    if uses_reflow_pairs(run):
        teacher, step = reflow_source(run, budget)
        fill = {"pairs": reflow_pairs(teacher, step), "teacher": checkpoint(teacher, step)}
        if not fill["pairs"].exists():
            draw_reflow_pairs(run, teacher, step)
    policy_type, overrides = TRAININGS[run]
    return [
        sys.executable,
        "-m",
        "lerobot_flowpolicies.study.train",
        f"--config_path={REPO / 'configs/pusht_keypoints_cpu.json'}",
        f"--policy.type={policy_type}",
        *policy_flags({k: str(v).format(**fill) for k, v in overrides.items()}),
        f"--steps={steps}",
        f"--save_freq={steps // 4}",
        f"--seed={training_seed(run)}",
        f"--output_dir={out}",
    ]


@contextmanager
def trainer_process(run: str, cmd: list[str]) -> Iterator[subprocess.Popen]:
    """Run the trainer `cmd` of `run` for the block, its output appended to outputs/pusht_study/<run>.log;
    terminate it if the block raises, and fail clearly if it exits non-zero."""
    log_path = WORK / f"{run}.log"
    WORK.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a") as log:
        trainer = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    try:
        yield trainer
    finally:
        if trainer.poll() is None:
            trainer.terminate()
            trainer.wait()
    if trainer.returncode != 0:
        raise SystemExit(f"training {run} failed (exit {trainer.returncode}); see {log_path}")


def saved_checkpoints(run: str, trainer: subprocess.Popen, start_step: int) -> Iterator[tuple[int, int, float]]:
    """Poll the trainer of `run` until it has exited and every checkpoint it saved has been yielded.

    Yields (from_step, to_step, wall_s) for each newly saved checkpoint: wall_s is the time the trainer ran
    in that segment, without the pauses asked for by the PAUSE file and without the time the caller spends
    between two yields.
    """
    recorded, active_since = start_step, time.perf_counter()
    while trainer.poll() is None or saved_step(run) > recorded:
        time.sleep(POLL_S)
        active_since += hold_while_pause_requested(trainer)
        step = saved_step(run)
        if step > recorded:
            yield recorded, step, time.perf_counter() - active_since
            recorded, active_since = step, time.perf_counter()


def train(run: str, steps: int, budget: int) -> None:
    """Train `run` to `steps` (resuming from its last checkpoint). As each checkpoint is saved, record its
    training segment and evaluate every setting whose checkpoint is ready, with the trainer paused (SIGSTOP)
    meanwhile: the two never share the cores, and results arrive during training."""
    start_step = saved_step(run)
    cmd = trainer_command(run, steps, budget)
    print(f"[study] training {run} from step {start_step}: {' '.join(cmd)}", flush=True)
    with trainer_process(run, cmd) as trainer:
        for from_step, to_step, wall in saved_checkpoints(run, trainer, start_step):
            record_segment(run, from_step, to_step, wall, cmd)
            with paused(trainer):
                evaluate_ready(run, steps)


def train_and_evaluate(run: str, steps: int, budget: int) -> None:
    """Train `run` to `steps` unless its final checkpoint exists, then evaluate whatever is still missing.
    `budget` is the study's step budget."""
    if not checkpoint(run, steps).is_dir():
        train(run, steps, budget)
    evaluate_ready(run, steps)


def evaluate(setting: str, step: int, n_episodes: int, final: bool) -> None:
    run, overrides = SETTINGS[setting]
    path = result_path(setting, step, n_episodes)
    if path.exists() or not checkpoint(run, step).is_dir():
        return
    out = WORK / "eval" / setting / f"{step:06d}_{n_episodes}"
    shutil.rmtree(out, ignore_errors=True)
    cmd = [
        str(BIN / "lerobot-eval"),
        f"--policy.path={checkpoint(run, step)}",
        *policy_flags(overrides),
        "--env.type=pusht",
        "--env.obs_type=environment_state_agent_pos",
        "--env.episode_length=300",
        f"--eval.n_episodes={n_episodes}",
        "--eval.batch_size=50",
        "--eval.use_async_envs=false",
        f"--seed={EVAL_SEED}",
        f"--output_dir={out}",
    ]
    print(f"[study] evaluating {setting} at step {step} on {n_episodes} episodes", flush=True)
    start = time.perf_counter()
    subprocess.run(
        cmd,
        check=True,
        capture_output=True,
        cwd=REPO,
        env={"HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy", "PATH": str(BIN)},
    )
    wall = time.perf_counter() - start
    info = json.loads((out / "eval_info.json").read_text())
    metrics = info["per_task"][0]["metrics"]
    result = {
        "setting": setting,
        "training_run": run,
        "step": step,
        "n_episodes": n_episodes,
        "env_seeds": [EVAL_SEED, EVAL_SEED + n_episodes - 1],
        "successes": metrics["successes"],
        "max_rewards": metrics["max_rewards"],
        "sum_rewards": metrics["sum_rewards"],
        "pc_success": info["overall"]["pc_success"],
        "avg_max_reward": info["overall"]["avg_max_reward"],
        "eval_wall_s": wall,
        "command": " ".join(cmd),
        "git_revision": git_revision(REPO),
        "machine": MACHINE,
        "gifs": [],
    }
    if final:  # rollouts of the first two env seeds, the same two for every setting
        GIFS.mkdir(parents=True, exist_ok=True)
        for i, video in enumerate(metrics["video_paths"][:2]):
            gif = GIFS / f"{setting}_seed{EVAL_SEED + i}.gif"
            video_to_gif(video, gif)
            result["gifs"].append(str(gif.relative_to(REPO)))
    write_result(path, result)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", nargs="+", default=list(TRAININGS), choices=list(TRAININGS))
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    benchmark_path = REPO / "report/results/benchmark_cpu.json"
    benchmark = json.loads(benchmark_path.read_text()) if benchmark_path.exists() else {"rows": []}
    runs = list(args.policies)
    steps = {run: run_steps(run, args.steps, benchmark) for run in runs}
    # a reflow run with neither checkpoints nor pairs yet needs its teacher's checkpoint: train the teacher first
    teachers = set()
    for run in [run for run in runs if uses_reflow_pairs(run)]:
        teacher, step = reflow_source(run, args.steps)
        if (
            results_missing(run, steps[run])
            and saved_step(run) == 0
            and not reflow_pairs(teacher, step).exists()
            and not checkpoint(teacher, step).is_dir()
        ):
            teachers.add(teacher)
            if teacher not in runs or runs.index(teacher) > runs.index(run):
                runs = [r for r in runs if r != teacher]
                runs.insert(runs.index(run), teacher)
                steps[teacher] = run_steps(teacher, args.steps, benchmark)
    for run in runs:
        if results_missing(run, steps[run]) or run in teachers:
            train_and_evaluate(run, steps[run], args.steps)


if __name__ == "__main__":
    main()
