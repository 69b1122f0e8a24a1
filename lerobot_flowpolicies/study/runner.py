"""The Push-T study's runner: train every run on the same budget, evaluate every setting, write the results.

Training runs `python -m lerobot_flowpolicies.study.train` (lerobot-train fed from memory) on the keypoint
config, checkpoints under `work` (not committed). A run cut off resumes from its last checkpoint
(`--resume=true`); each checkpoint's training segment (steps, wall time) is recorded in
`results`/train_<run>.json as soon as it is saved. Each setting is evaluated with lerobot-eval at 25% and 50% of
the budget (50 episodes) and at 100% (100 episodes), on the same env seeds for all, as soon as that checkpoint
exists, with the trainer paused meanwhile; its result (per-episode outcomes, command, git revision, machine)
goes to `results`/<setting>/step_<N>.json, and the final evaluation's first two rollouts to `gifs`. The
settings of `settings.LARGE_EVAL` are evaluated once more at their final checkpoint on 500 episodes
(episodes500_step_<N>.json). Whatever exists is skipped. The file `work`/PAUSE pauses training (not counted in
its wall time) until it is removed. Recorded commands name paths relative to the repository.

Reflow draws its fixed pairs (`lerobot-flowpolicies-reflow-pairs`, timed as part of its training) from a
checkpoint of its teacher run, flow_unet or diffusion, of its seed (`settings.reflow_source`; the shipped copy
of that run's final checkpoint serves where the study's own is gone): where neither pairs nor checkpoint exist,
that run is trained first. A warm-started reflow run also starts from that checkpoint's weights and trains for
the rest of the budget; the teacher's training up to that checkpoint is recorded with it. A run whose config
names another run's checkpoint ("{<run>}" its final one, "{<run>@<step>}" that step's: a distillation's teacher
or first weights) has that run trained first where the checkpoint is missing.
"""

import json
import shutil
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_flowpolicies.study import settings
from lerobot_flowpolicies.study.evaluation import lerobot_eval_command, read_eval_result, trained_policy_fields
from lerobot_flowpolicies.study.machine import describe_machine, git_revision
from lerobot_flowpolicies.study.media import video_to_gif
from lerobot_flowpolicies.study.settings import (
    FINAL_ONLY,
    LARGE_EVAL,
    LARGE_EVAL_EPISODES,
    LARGE_EVAL_PREFIX,
    SETTINGS,
    TRAININGS,
    as_trained,
    policy_flags,
    reflow_source,
    run_steps,
    study_inputs,
    training_seed,
)
from lerobot_flowpolicies.study.train import parse_train_log

EVAL_SEED = 100_000
CONFIG = "configs/pusht_keypoints_cpu.json"


def write_result(path: Path, data: dict) -> None:
    """Write `data` as JSON to `path`, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))


@contextmanager
def paused(trainer: subprocess.Popen, resume: bool = True) -> Iterator[None]:
    """Hold the trainer stopped (SIGSTOP) for the block, and continue it (SIGCONT) however the block ends, unless
    `resume` is False: then it stays held until it is terminated."""
    trainer.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        if resume:
            trainer.send_signal(signal.SIGCONT)


def evaluation_points(setting: str, steps: int) -> list[tuple[int, int]]:
    """(step, n_episodes): 50 episodes at 25% and 50% of the run's steps (not for a `FINAL_ONLY` setting), 100 at
    the end, and for a `LARGE_EVAL` setting 500 more at the end."""
    large = [(steps, LARGE_EVAL_EPISODES)] if setting in LARGE_EVAL else []
    if setting in FINAL_ONLY:
        return [(steps, 100), *large]
    return [(steps // 4, 50), (steps // 2, 50), (steps, 100), *large]


def settings_of(run: str) -> list[str]:
    """The evaluated settings of the training run `run`."""
    return [setting for setting, (r, _) in SETTINGS.items() if r == run]


def uses_reflow_pairs(run: str) -> bool:
    """Whether `run` trains on the reflow pairs table drawn from its teacher's checkpoint."""
    return "{pairs}" in TRAININGS[run][1].values()


@dataclass
class Study:
    """The study on one checkout: `repo` (configs, git revision), `work` (checkpoints, logs), `results` and
    `gifs` (what is committed); `benchmark` the step times that size equal-wall-time runs (`settings.run_steps`);
    `bin` holds the console scripts; the runner polls every `poll_s` seconds."""

    repo: Path
    work: Path
    results: Path
    gifs: Path
    benchmark: dict = field(default_factory=lambda: {"rows": []})
    bin: Path = Path(sys.executable).parent
    poll_s: float = 10.0
    pause_poll_s: float = 5.0

    @classmethod
    def in_repo(cls, repo: Path) -> "Study":
        """The layout of the repository: outputs/pusht_study, report/results/pusht, report/gifs, and its benchmark
        (`settings.read_benchmark`)."""
        return cls(
            repo,
            repo / "outputs/pusht_study",
            repo / "report/results/pusht",
            repo / "report/gifs",
            settings.read_benchmark(repo),
        )

    def __post_init__(self):
        self.machine = describe_machine()

    @property
    def pause_file(self) -> Path:
        return self.work / "PAUSE"

    @property
    def dataset(self) -> str:
        return json.loads((self.repo / CONFIG).read_text())["dataset"]["repo_id"]

    def relative(self, cmd: list[str]) -> str:
        """A command as the results record it: paths inside the repository relative to it."""
        return " ".join(cmd).replace(f"{self.repo}/", "")

    def checkpoint(self, run: str, step: int) -> Path:
        return settings.checkpoint(self.work, run, step)

    def trained_checkpoint(self, run: str, step: int) -> Path:
        """The checkpoint of `run` at `step`: the study's own where it exists, else the exporter's copy of that
        run's final checkpoint in report/checkpoints/<run> (shipped only once its logged losses equalled the
        committed run's) when `step` is that run's last."""
        own = self.checkpoint(run, step)
        shipped = self.repo / settings.SHIPPED_CHECKPOINTS / run
        if own.is_dir() or not (shipped / "train_config.json").is_file():
            return own
        train = json.loads((shipped / "train_config.json").read_text())
        return shipped if (train["steps"], train["seed"]) == (step, training_seed(run)) else own

    def reflow_pairs(self, teacher: str, step: int) -> Path:
        """The reflow pairs table drawn from the checkpoint of the run `teacher` at `step`."""
        return self.work / f"reflow_pairs_{teacher}_{step:06d}.safetensors"

    def result_path(self, setting: str, step: int, n_episodes: int) -> Path:
        prefix = LARGE_EVAL_PREFIX if n_episodes == LARGE_EVAL_EPISODES else ""
        return self.results / setting / f"{prefix}step_{step:06d}.json"

    def saved_step(self, run: str) -> int:
        """The step of the run's last complete checkpoint (lerobot-train re-links `last` after saving), or 0."""
        last = self.work / run / "checkpoints" / "last"
        return int(last.resolve().name) if last.is_dir() else 0

    def provenance(self) -> dict:
        return {"git_revision": git_revision(self.repo), "machine": self.machine}

    def record_segment(self, run: str, from_step: int, to_step: int, wall: float, cmd: list[str]) -> None:
        """Append the training segment (from_step, to_step] with its wall time (eval pauses excluded) to
        train_<run>.json, so that a run cut off and resumed keeps its cost."""
        info_path = self.results / f"train_{run}.json"
        info = json.loads(info_path.read_text()) if info_path.exists() else {"run": run, "segments": []}
        if to_step <= info.get("steps_done", 0):  # retrained (as a reflow teacher): keep the first run's cost
            return
        log = parse_train_log((self.work / f"{run}.log").read_text())
        logged = [r for r in log if from_step < r["step"] <= to_step]
        info["segments"].append(
            {
                "from_step": from_step,
                "to_step": to_step,
                "wall_s": wall,
                "command": self.relative(cmd),
                # median over log intervals: robust to an interval that held a pause (SIGSTOP)
                "logged_step_s": statistics.median(r["update_s"] + r["data_s"] for r in logged),
                **self.provenance(),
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

    def draw_reflow_pairs(self, run: str, teacher: str, step: int) -> None:
        """Draw the reflow pairs table of `run` from the checkpoint of the run `teacher` at `step`, and record its
        wall time as part of `run`'s training cost (train_<run>.json)."""
        pairs_path = self.reflow_pairs(teacher, step)
        cmd = [
            str(self.bin / "lerobot-flowpolicies-reflow-pairs"),
            f"--teacher={self.trained_checkpoint(teacher, step)}",
            f"--repo-id={self.dataset}",
            f"--output={pairs_path}",
        ]
        print(f"[study] drawing reflow pairs: {' '.join(cmd)}", flush=True)
        self.work.mkdir(parents=True, exist_ok=True)  # nothing was trained here before: the teacher is shipped
        start = time.perf_counter()
        with open(pairs_path.with_suffix(".log"), "w") as log:
            subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT, cwd=self.repo)
        wall = time.perf_counter() - start
        pairs = {"teacher_step": step, "wall_s": wall, "command": self.relative(cmd), **self.provenance()}
        self.record_start(run, teacher, step, pairs)

    def record_start(self, run: str, teacher: str, step: int, pairs: dict | None = None) -> None:
        """Start train_<run>.json with what the reflow run `run` costs before its first step, where recorded: the
        drawing of its pairs (`pairs`; by default the record of the run that drew the same table) and, if it is
        warm-started, its teacher's training up to `step`."""
        if pairs is None:
            table = self.reflow_pairs(teacher, step).name
            drawn = [json.loads(path.read_text()) for path in sorted(self.results.glob("train_*.json"))]
            pairs = next(
                (
                    info["reflow_pairs"] | {"drawn_for": info["run"]}
                    for info in drawn
                    if table in info.get("reflow_pairs", {}).get("command", "")
                ),
                None,
            )
        info = {"run": run, "segments": [], "wall_s": 0.0}
        if pairs is not None:
            info |= {"wall_s": pairs["wall_s"], "reflow_pairs": pairs}
        if settings.warm_started(run) and (self.results / f"train_{teacher}.json").exists():
            info["warm_start"] = self.teacher_cost(teacher, step)
        write_result(self.results / f"train_{run}.json", info)

    def teacher_cost(self, teacher: str, step: int) -> dict:
        """The run `teacher`'s recorded training up to `step`: the part of the budget a warm-started student
        inherits."""
        info = json.loads((self.results / f"train_{teacher}.json").read_text())
        segments = [s for s in info["segments"] if s["to_step"] <= step]
        return {"run": teacher, "steps": step, "wall_s": sum(s["wall_s"] for s in segments)}

    def hold_while_pause_requested(self, trainer: subprocess.Popen) -> float:
        """Hold the trainer stopped while the PAUSE file exists; returns the seconds it was held."""
        if not self.pause_file.exists():
            return 0.0
        print(f"[study] paused while {self.pause_file} exists", flush=True)
        start = time.perf_counter()
        with paused(trainer):
            while self.pause_file.exists():
                time.sleep(self.pause_poll_s)
        held = time.perf_counter() - start
        print(f"[study] resumed after {held:.0f} s", flush=True)
        return held

    def missing_steps(self, run: str, steps: int) -> set[int]:
        """The steps of `run` at which a result of one of its settings (`evaluation_points`) is missing."""
        return {
            step
            for setting in settings_of(run)
            for step, n in evaluation_points(setting, steps)
            if not self.result_path(setting, step, n).exists()
        }

    def results_missing(self, run: str, steps: int) -> bool:
        return bool(self.missing_steps(run, steps))

    def needs_training(self, run: str, steps: int) -> bool:
        """Whether a result of `run` is missing at a step that has no checkpoint to evaluate (`trained_checkpoint`)."""
        return any(not self.trained_checkpoint(run, step).is_dir() for step in self.missing_steps(run, steps))

    def evaluate_ready(self, run: str, steps: int) -> None:
        """Evaluate every setting of `run` at each evaluation point whose checkpoint exists and result does not,
        the 100-episode points of all settings before any 500-episode one."""
        points = [(step, n, setting) for setting in settings_of(run) for step, n in evaluation_points(setting, steps)]
        for step, n_episodes, setting in sorted(points, key=lambda p: (p[1] == LARGE_EVAL_EPISODES, p[0])):
            self.evaluate(setting, step, n_episodes, final=step == steps and n_episodes != LARGE_EVAL_EPISODES)

    def steps_of(self, run: str, budget: int) -> int:
        """The training steps of `run` in a study of `budget` steps (`settings.run_steps`, from this study's
        benchmark)."""
        return run_steps(run, budget, self.benchmark)

    def input_checkpoints(self, run: str, budget: int) -> dict[str, tuple[str, int]]:
        """Each config field of `run` that names another study run's checkpoint (`study_inputs`) -> (that run, the
        step of the checkpoint: the one named, else that run's last, `steps_of`)."""
        return {
            field: (source, self.steps_of(source, budget) if step is None else step)
            for field, (source, step) in study_inputs(run).items()
        }

    def missing_inputs(self, run: str, budget: int) -> list[tuple[str, int]]:
        """(run, step) of each checkpoint that training `run` needs and this machine lacks (`trained_checkpoint`):
        those its config names, and, before its first step, its reflow teacher's where its pairs are still to be
        drawn or it starts from the teacher's weights."""
        needed = list(self.input_checkpoints(run, budget).values())
        if uses_reflow_pairs(run) and self.saved_step(run) == 0:
            teacher, step = reflow_source(run, budget)
            if not self.reflow_pairs(teacher, step).exists() or settings.warm_started(run):
                needed.append((teacher, step))
        return [(source, step) for source, step in needed if not self.trained_checkpoint(source, step).is_dir()]

    def trainer_command(self, run: str, steps: int, budget: int) -> list[str]:
        """The study trainer's command for `run`: resume from its last checkpoint, or else start afresh in an
        emptied output folder, first drawing the reflow pairs if the run trains on them and they are missing."""
        out = self.work / run
        trainer = [sys.executable, "-m", "lerobot_flowpolicies.study.train"]
        if self.saved_step(run):
            return [
                *trainer,
                "--resume=true",
                f"--config_path={out / 'checkpoints/last/pretrained_model/train_config.json'}",
            ]
        shutil.rmtree(out, ignore_errors=True)
        (self.work / f"{run}.log").unlink(missing_ok=True)  # the log of the run this one replaces
        fill = {}
        if uses_reflow_pairs(run):
            teacher, step = reflow_source(run, budget)
            fill = {"pairs": self.reflow_pairs(teacher, step), "teacher": self.trained_checkpoint(teacher, step)}
            if not fill["pairs"].exists():
                self.draw_reflow_pairs(run, teacher, step)
            elif not (self.results / f"train_{run}.json").exists():
                self.record_start(run, teacher, step)
        policy_type, overrides = TRAININGS[run]
        checkpoints = {
            field: self.trained_checkpoint(source, step)
            for field, (source, step) in self.input_checkpoints(run, budget).items()
        }
        return [
            *trainer,
            f"--config_path={self.repo / CONFIG}",
            f"--policy.type={policy_type}",
            *policy_flags({k: str(v).format(**fill) for k, v in (overrides | checkpoints).items()}),
            f"--steps={steps}",
            f"--save_freq={steps // 4}",
            f"--seed={training_seed(run)}",
            f"--output_dir={out}",
        ]

    @contextmanager
    def trainer_process(self, run: str, cmd: list[str]) -> Iterator[subprocess.Popen]:
        """Run the trainer `cmd` of `run` for the block, its output appended to `work`/<run>.log; terminate it
        if the block raises, and fail clearly if it exits non-zero."""
        log_path = self.work / f"{run}.log"
        self.work.mkdir(parents=True, exist_ok=True)
        with open(log_path, "a") as log:
            trainer = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=self.repo)
        try:
            yield trainer
        finally:
            stopped = trainer.poll() is None  # still running (or held) when the block ends: stopped on purpose
            if stopped:
                trainer.terminate()
                trainer.send_signal(signal.SIGCONT)  # a held trainer takes the signal as it continues
                trainer.wait()
        if not stopped and trainer.returncode != 0:
            raise SystemExit(f"training {run} failed (exit {trainer.returncode}); see {log_path}")

    def saved_checkpoints(
        self, run: str, trainer: subprocess.Popen, start_step: int
    ) -> Iterator[tuple[int, int, float]]:
        """Poll the trainer of `run` until it has exited and every checkpoint it saved has been yielded.

        Yields (from_step, to_step, wall_s) for each newly saved checkpoint: wall_s is the time the trainer ran
        in that segment, without the pauses asked for by the PAUSE file and without the time the caller spends
        between two yields.
        """
        recorded, active_since = start_step, time.perf_counter()
        while trainer.poll() is None or self.saved_step(run) > recorded:
            time.sleep(self.poll_s)
            active_since += self.hold_while_pause_requested(trainer)
            step = self.saved_step(run)
            if step > recorded:
                yield recorded, step, time.perf_counter() - active_since
                recorded, active_since = step, time.perf_counter()

    def train(self, run: str, steps: int, budget: int, stop_at: int | None = None) -> None:
        """Train `run` to `steps` (resuming from its last checkpoint), or stop once the checkpoint at `stop_at`
        is saved (its learning-rate schedule still that of `steps`). As each checkpoint is saved, record its
        training segment and evaluate every setting whose checkpoint is ready, with the trainer paused (SIGSTOP)
        meanwhile: the two never share the cores, and results arrive during training."""
        start_step = self.saved_step(run)
        cmd = self.trainer_command(run, steps, budget)
        print(f"[study] training {run} from step {start_step}: {' '.join(cmd)}", flush=True)
        with self.trainer_process(run, cmd) as trainer:
            for from_step, to_step, wall in self.saved_checkpoints(run, trainer, start_step):
                self.record_segment(run, from_step, to_step, wall, cmd)
                done = stop_at is not None and to_step >= stop_at
                with paused(trainer, resume=not done):
                    self.evaluate_ready(run, steps)
                if done:  # terminated still held: it trains no further than this checkpoint
                    break

    def train_and_evaluate(self, run: str, steps: int, budget: int, teacher_step: int | None = None) -> None:
        """Train `run` to `steps` unless its final checkpoint exists or every missing result can be evaluated
        from a shipped checkpoint, then evaluate whatever is still missing. A run whose checkpoint another run
        needs (`teacher_step`: the step of that checkpoint) is trained even where no result is missing, then only
        up to that step; if that checkpoint is still missing (its run trained past it, which lerobot-train cannot
        resume back to), the study stops and says so. `budget` is the study's step budget."""
        missing = self.needs_training(run, steps)
        if not self.checkpoint(run, steps).is_dir() and (teacher_step is not None or missing):
            self.train(run, steps, budget, stop_at=None if missing else teacher_step)
        if teacher_step is not None and not self.trained_checkpoint(run, teacher_step).is_dir():
            raise SystemExit(
                f"{run} has no checkpoint at step {teacher_step}, which another run needs, and its training is past "
                f"it: remove {self.work / run} to train it again"
            )
        self.evaluate_ready(run, steps)

    def setting_checkpoint(self, setting: str, step: int) -> tuple[Path, dict]:
        """(checkpoint, overrides) that evaluate `setting` at `step`: `trained_checkpoint`, and the setting's
        overrides, made `as_trained` where that is the shipped copy, whose config's defaults are not as trained."""
        run, overrides = SETTINGS[setting]
        checkpoint = self.trained_checkpoint(run, step)
        if checkpoint != self.checkpoint(run, step):
            overrides = as_trained(run, overrides, trained_policy_fields(checkpoint))
        return checkpoint, overrides

    def evaluate(self, setting: str, step: int, n_episodes: int, final: bool) -> None:
        """Evaluate `setting` at `step` on `n_episodes` from env seed `EVAL_SEED`, unless its result exists or its
        checkpoint (`trained_checkpoint`) does not; `final`: also keep GIFs of its first two rollouts."""
        run, path = SETTINGS[setting][0], self.result_path(setting, step, n_episodes)
        if path.exists():
            return
        checkpoint, overrides = self.setting_checkpoint(setting, step)
        if not checkpoint.is_dir():
            return
        out = self.work / "eval" / setting / f"{step:06d}_{n_episodes}"
        shutil.rmtree(out, ignore_errors=True)
        cmd = lerobot_eval_command(
            self.bin / "lerobot-eval",
            checkpoint,
            out,
            n_episodes,
            flags=policy_flags(overrides),
            seed=EVAL_SEED,
            episode_length=300,
            batch_size=50,
        )
        print(f"[study] evaluating {setting} at step {step} on {n_episodes} episodes", flush=True)
        start = time.perf_counter()
        env = {"HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy", "PATH": str(self.bin)}
        subprocess.run(cmd, check=True, capture_output=True, cwd=self.repo, env=env)
        wall = time.perf_counter() - start
        outcome = read_eval_result(out)
        result = {
            "setting": setting,
            "training_run": run,
            "step": step,
            "n_episodes": n_episodes,
            "env_seeds": [EVAL_SEED, EVAL_SEED + n_episodes - 1],
            **{
                key: outcome[key] for key in ("successes", "max_rewards", "sum_rewards", "pc_success", "avg_max_reward")
            },
            "eval_wall_s": wall,
            "command": self.relative(cmd),
            **self.provenance(),
            "gifs": [],
        }
        if final:  # rollouts of the first two env seeds, the same two for every setting
            self.gifs.mkdir(parents=True, exist_ok=True)
            for i, video in enumerate(outcome["video_paths"][:2]):
                gif = self.gifs / f"{setting}_seed{EVAL_SEED + i}.gif"
                video_to_gif(video, gif)
                result["gifs"].append(str(gif.relative_to(self.repo)))
        write_result(path, result)

    def run(self, runs: list[str], budget: int) -> None:
        """Train and evaluate `runs` in order, with `budget` steps each (`steps_of`); a run whose
        training needs a checkpoint this machine lacks (`missing_inputs`: a teacher, first weights, the checkpoint
        that draws its reflow pairs) gets that run trained first, and so on down the chain."""
        runs = list(runs)
        teachers: dict[str, int] = {}  # run trained for another -> the latest step of it that one needs
        pending = list(runs)
        while pending:
            run = pending.pop(0)
            if not (self.needs_training(run, self.steps_of(run, budget)) or run in teachers):
                continue
            for source, step in self.missing_inputs(run, budget):
                teachers[source] = max(step, teachers.get(source, 0))
                if source in runs and runs.index(source) > runs.index(run):
                    runs.remove(source)
                if source not in runs:
                    runs.insert(runs.index(run), source)
                pending.append(source)
        for run in runs:
            steps = self.steps_of(run, budget)
            if self.results_missing(run, steps) or run in teachers:
                self.train_and_evaluate(run, steps, budget, teacher_step=teachers.get(run))
