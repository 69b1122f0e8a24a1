"""Keep a Push-T study checkpoint in the repository, in the Hub layout, with its model card and measured results.

    python scripts/export_checkpoint.py --run flow_unet [--step 20000]

Copies outputs/pusht_study/<run>/checkpoints/<step>/pretrained_model (config, weights, processors, train
config: what `save_pretrained` writes) to report/checkpoints/<run>/ and writes its README.md: this plugin's
model card (`lerobot_flowpolicies.common.model_card`) with the training command of
report/results/pusht/train_<run>.json and the results of report/results/pusht/<setting>/step_<step>.json
(and episodes500_step_<step>.json) for every setting of the run. The checkpoint must be the study's own:
the losses its trainer logged (outputs/pusht_study/<run>.log) must equal the committed ones, or nothing is
written. Publish the folder with `hf upload <user>/<name> report/checkpoints/<run>`.
"""

import argparse
import json
import shutil
from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig

import lerobot_flowpolicies.registry  # noqa: F401  (registers the policy types)
from lerobot_flowpolicies.common.model_card import dataset_card_fields, make_model_card
from lerobot_flowpolicies.study.machine import describe_machine
from lerobot_flowpolicies.study.settings import SETTINGS, checkpoint, nfe, policy_flags
from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "outputs/pusht_study"
RESULTS = REPO / "report/results/pusht"


def relative(command: str) -> str:
    """A recorded command with this checkout's absolute paths made relative to the repository."""
    return command.replace(f"{REPO}/", "")


def check_logged_losses(committed_path: Path, log_path: Path) -> None:
    """Raise unless the retrained run's log (`log_path`, the study trainer's) holds the losses of the committed
    run (`committed_path`, its train_<run>.json), to the logged digits.

    Assumes the machine: the trainer is deterministic on one machine, but another CPU model's kernels can round
    differently and a 20,000-step run then drifts off the committed losses. The error names both machines."""
    committed_run = json.loads(committed_path.read_text())
    committed = [row["loss"] for row in committed_run["train_log"]]
    logged = [row["loss"] for row in parse_train_log(log_path.read_text())]
    machines = sorted({segment.get("machine", "not recorded") for segment in committed_run["segments"]})
    where = f"(committed run trained on: {'; '.join(machines)}; this machine: {describe_machine()})"
    if len(logged) != len(committed):
        raise SystemExit(f"{log_path.name}: the log holds {len(logged)} losses, the committed run {len(committed)}")
    for i, (ours, theirs) in enumerate(zip(logged, committed, strict=True)):
        if ours != theirs:
            raise SystemExit(
                f"{log_path.name}: logged loss {i} is {ours}, the committed run's {theirs} {where}. On the same "
                "machine this means other code or settings; on another CPU model it can be its rounding alone."
            )


def measured_results(run: str, step: int) -> list[dict]:
    """The committed evaluations (100 episodes, and 500 where run) of every setting of `run` at `step`, with
    its setting's network calls and `lerobot-eval` flags."""
    rows = []
    for setting, (training_run, overrides) in SETTINGS.items():
        if training_run != run:
            continue
        flags = " ".join(policy_flags(overrides))
        paths = sorted((RESULTS / setting).glob(f"*step_{step:06d}.json"), reverse=True)  # step_ before episodes
        for path in paths:
            result = json.loads(path.read_text())
            rows.append(result | {"nfe": nfe(setting), "flags": flags, "command": relative(result["command"])})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", required=True, help="a training run of the study (lerobot_flowpolicies.study)")
    parser.add_argument("--step", type=int, default=20_000)
    args = parser.parse_args()
    source = checkpoint(WORK, args.run, args.step)
    if not source.is_dir():
        raise SystemExit(f"No checkpoint at {source}: train it with python scripts/pusht_study.py")
    check_logged_losses(RESULTS / f"train_{args.run}.json", WORK / f"{args.run}.log")
    target = REPO / "report/checkpoints" / args.run
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(source, target)

    config = PreTrainedConfig.from_pretrained(target)
    train_config = json.loads((target / "train_config.json").read_text())
    train = json.loads((RESULTS / f"train_{args.run}.json").read_text())
    repo_id = train_config["dataset"]["repo_id"]
    results = measured_results(args.run, args.step)
    revisions = sorted({r["git_revision"][:7] for r in results})
    machines = sorted({r["machine"] for r in results})
    env = train_config["env"]
    card = make_model_card(
        config,
        repo_id,
        repo_id=f"<hf_user>/{args.run}_pusht",
        training={k: train_config[k] for k in ("steps", "batch_size", "seed")},
        dataset=dataset_card_fields(LeRobotDatasetMetadata(repo_id)),
        training_command=relative(train["segments"][0]["command"]),
        started_from=(
            f"the `{train['warm_start']['run']}` run's checkpoint at step {train['warm_start']['steps']} (its reflow "
            f"teacher, which also drew the pairs): {train['warm_start']['steps'] + args.step} steps in all"
        )
        if "warm_start" in train
        else None,
        env=EnvConfig.get_choice_class(env["type"])(obs_type=env["obs_type"]),
        results=results,
        results_note=(
            f"`lerobot-eval` on gym-pusht ({'; '.join(machines)}; lerobot-flowpolicies revision "
            f"{', '.join(revisions)}), e.g. `{results[0]['command']}`. Success: the T covers at least 95% of its "
            "target; average max reward: the Diffusion Policy paper's Push-T score."
        )
        if results
        else "",
    )
    card.save(target / "README.md")
    size = sum(p.stat().st_size for p in target.iterdir()) / 2**20
    print(f"Wrote {target} ({size:.1f} MB): {', '.join(sorted(p.name for p in target.iterdir()))}")


if __name__ == "__main__":
    main()
