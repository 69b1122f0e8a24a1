"""What the main job (scripts/main_job.sh) shows: the shipped policy's success at each K, a GIF, the short run.

    python scripts/main_job_summary.py outputs/main_job

Reads <out>/eval_k1 and <out>/eval_k10 (lerobot-eval's eval_info.json) and <out>/train.log (lerobot-train's
log), prints the results, and writes <out>/rollout_k10.gif: the first rendered K = 10 episode that succeeds,
else the first rendered one.
"""

import json
import sys
from pathlib import Path

from lerobot_flowpolicies.study.media import video_to_gif
from lerobot_flowpolicies.study.train import parse_train_log


def main() -> None:
    out = Path(sys.argv[1])
    for k in (1, 10):
        info = json.loads((out / f"eval_k{k}" / "eval_info.json").read_text())
        o = info["overall"]
        print(
            f"flow_unet (report/checkpoints/flow_unet) at K = {k}: success {o['pc_success']:.0f}% "
            f"({sum(info['per_task'][0]['metrics']['successes'])} of {o['n_episodes']} episodes), "
            f"avg max reward {o['avg_max_reward']:.3f}"
        )
    metrics = json.loads((out / "eval_k10" / "eval_info.json").read_text())["per_task"][0]["metrics"]
    rendered = list(zip(metrics["video_paths"], metrics["successes"], strict=False))
    video, success = next(((v, s) for v, s in rendered if s), rendered[0])
    gif = out / "rollout_k10.gif"
    video_to_gif(video, gif)
    print(f"GIF of a {'successful' if success else 'failed (no rendered episode succeeded)'} K = 10 rollout: {gif}")
    log = parse_train_log((out / "train.log").read_text())
    print(
        f"lerobot-train flow_unet: {log[-1]['step']} steps, loss {log[0]['loss']:.3f} at step {log[0]['step']} -> "
        f"{log[-1]['loss']:.3f}; checkpoint {out}/train/checkpoints/last/pretrained_model. The training path "
        "works end to end, but a run this short does not yet push the T: the shipped checkpoint took 20,000 "
        "steps (python scripts/pusht_study.py)."
    )


if __name__ == "__main__":
    main()
