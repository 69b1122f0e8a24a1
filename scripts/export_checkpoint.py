"""Keep a Push-T study checkpoint in the repository, in the Hub layout, with its model card and measured results.

    python scripts/export_checkpoint.py --run flow_unet [--step 20000] [--in-place]

Copies outputs/pusht_study/<run>/checkpoints/<step>/pretrained_model (config, weights, processors, train
config: what `save_pretrained` writes) to report/checkpoints/<run>/ and writes its README.md: this plugin's
model card (`lerobot_flowpolicies.common.model_card`) with the training command of
report/results/pusht/train_<run>.json and the results of report/results/pusht/<setting>/step_<step>.json
(and episodes500_step_<step>.json) for every setting of the run. The checkpoint must be the study's own:
the losses its trainer logged (outputs/pusht_study/<run>.log) must equal the committed ones, or nothing is
written. The shipped config holds no path of the training machine (`ship_config`) and evaluates as the run's
`settings.SHIPPED_DEFAULTS` setting; each card row names the flags that give it. `--in-place` rewrites config and
card of the folder already in report/checkpoints/ (its weights unchanged), where the study's outputs are gone.
Publish the folder with `hf upload <user>/<name> report/checkpoints/<run>`.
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
from lerobot_flowpolicies.study.evaluation import trained_policy_fields
from lerobot_flowpolicies.study.machine import describe_machine
from lerobot_flowpolicies.study.settings import (
    SETTINGS,
    SHIPPED_DEFAULTS,
    as_trained,
    checkpoint,
    nfe,
    policy_flags,
    study_inputs,
)
from lerobot_flowpolicies.study.tables import inherited
from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "outputs/pusht_study"
RESULTS = REPO / "report/results/pusht"
TRAINING_ONLY = (  # config fields naming files
    "pretrained_path",
    "reflow_pairs_path",
    "reflow_teacher_path",
    "teacher_path",
    "generator_init_path",
    "student_init_path",
)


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


def ship_config(folder: Path, defaults: dict) -> None:
    """Clear the paths that exist only where the checkpoint was trained (`TRAINING_ONLY`, the output folder) from
    the folder's config.json and train_config.json, and make `defaults` (evaluation-time overrides) the config's."""
    config = json.loads((folder / "config.json").read_text())
    config |= {key: None for key in TRAINING_ONLY if key in config} | defaults
    (folder / "config.json").write_text(json.dumps(config, indent=4) + "\n")
    train = json.loads((folder / "train_config.json").read_text())
    train["policy"] |= {key: None for key in TRAINING_ONLY if key in train["policy"]}
    train |= {"output_dir": None, "checkpoint_path": None}
    (folder / "train_config.json").write_text(json.dumps(train, indent=4) + "\n")


def measured_results(run: str, step: int, trained_policy: dict) -> list[dict]:
    """The committed evaluations (100 episodes, and 500 where run) of every setting of `run` at `step`, with
    its setting's network calls and the `lerobot-eval` flags that give it from the shipped config
    (`settings.as_trained`, from the train config's policy fields `trained_policy`)."""
    rows = []
    for setting, (training_run, overrides) in SETTINGS.items():
        if training_run != run:
            continue
        flags = " ".join(policy_flags(as_trained(run, overrides, trained_policy)))
        paths = sorted((RESULTS / setting).glob(f"*step_{step:06d}.json"), reverse=True)  # step_ before episodes
        for path in paths:
            result = json.loads(path.read_text())
            rows.append(result | {"nfe": nfe(setting), "flags": flags})
    return rows


def started_from(run: str, train: dict, step: int) -> str | None:
    """What the card says `run`'s training started from: its reflow teacher's checkpoint (train_<run>.json's
    `train` warm_start), or the study runs' checkpoints its config names (`study_inputs`), with the steps of all
    the training it builds on (`inherited`) and its own `step`; None for a run trained from scratch."""
    if "warm_start" in train:
        return (
            f"the `{train['warm_start']['run']}` run's checkpoint at step {train['warm_start']['steps']} (its reflow "
            f"teacher, which also drew the pairs): {train['warm_start']['steps'] + step} steps in all"
        )
    fields = [
        f"`{field}`: the `{source}` run's checkpoint" + ("" if at is None else f" at step {at}")
        for field, (source, at) in study_inputs(run).items()
    ]
    if not fields:
        return None
    return f"{'; '.join(fields)} ({inherited(RESULTS, run)['steps'] + step} steps in all)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", required=True, help="a training run of the study (lerobot_flowpolicies.study)")
    parser.add_argument("--step", type=int, default=20_000)
    parser.add_argument("--in-place", action="store_true", help="rewrite the shipped folder's config and card")
    args = parser.parse_args()
    target = REPO / "report/checkpoints" / args.run
    if not args.in_place:
        source = checkpoint(WORK, args.run, args.step)
        if not source.is_dir():
            raise SystemExit(f"No checkpoint at {source}: train it with python scripts/pusht_study.py")
        check_logged_losses(RESULTS / f"train_{args.run}.json", WORK / f"{args.run}.log")
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(source, target)
    train_config = json.loads((target / "train_config.json").read_text())
    shipped, why = SHIPPED_DEFAULTS[args.run]
    defaults = SETTINGS[shipped][1]
    ship_config(target, defaults)
    config = PreTrainedConfig.from_pretrained(target)
    train = json.loads((RESULTS / f"train_{args.run}.json").read_text())
    repo_id = train_config["dataset"]["repo_id"]
    results = measured_results(args.run, args.step, trained_policy_fields(target))
    revisions = sorted({r["git_revision"][:7] for r in results})
    machines = sorted({r["machine"] for r in results})
    env = train_config["env"]
    card = make_model_card(
        config,
        repo_id,
        repo_id=f"<hf_user>/{args.run}_pusht",
        training={k: train_config[k] for k in ("steps", "batch_size", "seed")},
        dataset=dataset_card_fields(LeRobotDatasetMetadata(repo_id)),
        training_command=train["segments"][0]["command"],
        started_from=started_from(args.run, train, args.step),
        env=EnvConfig.get_choice_class(env["type"])(obs_type=env["obs_type"]),
        results=results,
        results_note=(
            f"`lerobot-eval` on gym-pusht ({'; '.join(machines)}; lerobot-flowpolicies revision "
            f"{', '.join(revisions)}), e.g. `{results[0]['command']}`. Success: the T covers at least 95% of its "
            "target; average max reward: the Diffusion Policy paper's Push-T score."
        )
        if results
        else "",
        defaults_note=f"The config evaluates as `{shipped}` by default (`{' '.join(policy_flags(defaults))}`): {why}.",
    )
    card.save(target / "README.md")
    size = sum(p.stat().st_size for p in target.iterdir()) / 2**20
    print(f"Wrote {target} ({size:.1f} MB): {', '.join(sorted(p.name for p in target.iterdir()))}")


if __name__ == "__main__":
    main()
