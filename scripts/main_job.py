"""The main job: the study's shipped flow_unet checkpoint evaluated with lerobot-eval at K = 1 and K = 10 network
calls per action chunk, a GIF of a rollout, and a short lerobot-train of flow_unet that runs the training path.

    python scripts/main_job.py [--episodes 20] [--train-steps 100] [--out outputs/main_job]

Prints each result: success and average max reward of report/checkpoints/flow_unet at each K on env seeds
100000 on, the GIF (OUT/rollout_k10.gif: the first rendered K = 10 episode that succeeds, else the first), and
the short run's losses (its log: OUT/train.log).
"""

import argparse
import os
import shutil
import sys
from pathlib import Path

from lerobot_flowpolicies.study.evaluation import lerobot_eval_command, read_eval_result
from lerobot_flowpolicies.study.logged_run import run_logged
from lerobot_flowpolicies.study.media import video_to_gif
from lerobot_flowpolicies.study.train import parse_train_log

REPO = Path(__file__).resolve().parents[1]
POLICY = "report/checkpoints/flow_unet"
BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "SDL_VIDEODRIVER": "dummy"}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per K")
    parser.add_argument("--train-steps", type=int, default=100)
    parser.add_argument("--out", type=Path, default=REPO / "outputs/main_job")
    args = parser.parse_args(argv)
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    results = {}
    for k in (1, 10):
        print(f"== lerobot-eval: {POLICY} at K = {k}, {args.episodes} episodes", flush=True)
        out = args.out / f"eval_k{k}"
        flags = [f"--policy.num_inference_steps={k}"]
        cmd = lerobot_eval_command(BIN / "lerobot-eval", POLICY, out, args.episodes, flags=flags, seed=100_000)
        run_logged(cmd, args.out / f"eval_k{k}.log", REPO, ENV)
        results[k] = read_eval_result(out)
    print(f"== lerobot-train: flow_unet for {args.train_steps} steps", flush=True)
    train_cmd = [
        str(BIN / "lerobot-train"),
        "--config_path=configs/pusht_keypoints_cpu.json",
        "--policy.type=flow_unet",
        f"--steps={args.train_steps}",
        f"--save_freq={args.train_steps}",
        f"--log_freq={max(1, args.train_steps // 4)}",
        f"--output_dir={args.out / 'train'}",
    ]
    run_logged(train_cmd, args.out / "train.log", REPO, ENV)

    for k, result in results.items():
        print(
            f"flow_unet ({POLICY}) at K = {k}: success {result['pc_success']:.0f}% "
            f"({sum(result['successes'])} of {result['n_episodes']} episodes), "
            f"avg max reward {result['avg_max_reward']:.3f}"
        )
    rendered = list(zip(results[10]["video_paths"], results[10]["successes"], strict=False))
    video, success = next(((v, s) for v, s in rendered if s), rendered[0])
    gif = args.out / "rollout_k10.gif"
    video_to_gif(video, gif)
    print(f"GIF of a {'successful' if success else 'failed (no rendered episode succeeded)'} K = 10 rollout: {gif}")
    log = parse_train_log((args.out / "train.log").read_text())
    print(
        f"lerobot-train flow_unet: {log[-1]['step']} steps, loss {log[0]['loss']:.3f} at step {log[0]['step']} -> "
        f"{log[-1]['loss']:.3f}; checkpoint {args.out}/train/checkpoints/last/pretrained_model. The training path "
        "works end to end, but a run this short does not yet push the T: the shipped checkpoint took 20,000 "
        "steps (python scripts/pusht_study.py)."
    )


if __name__ == "__main__":
    main()
