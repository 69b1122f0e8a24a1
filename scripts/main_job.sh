#!/usr/bin/env bash
# The short main job: train flow_unet briefly on the local Push-T keypoint data with lerobot-train,
# evaluate a few episodes with lerobot-eval (K = 1 and K = 10, same checkpoint), write a GIF.
#   bash scripts/main_job.sh [STEPS]      (default 1000 steps: about 5 minutes on 2 CPU cores)
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 SDL_VIDEODRIVER=dummy
STEPS=${1:-1000}
OUT=outputs/main_job
rm -rf "$OUT"
.venv/bin/lerobot-train --config_path=configs/pusht_keypoints_cpu.json --policy.type=flow_unet \
  --steps="$STEPS" --save_freq="$STEPS" --output_dir="$OUT/train"
for k in 1 10; do
  .venv/bin/lerobot-eval --policy.path="$OUT/train/checkpoints/last/pretrained_model" \
    --policy.num_inference_steps=$k --env.type=pusht --env.obs_type=environment_state_agent_pos \
    --eval.n_episodes=4 --eval.batch_size=4 --eval.use_async_envs=false --seed=100000 --output_dir="$OUT/eval_k$k"
done
.venv/bin/python scripts/video_to_gif.py "$OUT/eval_k10/videos/pusht_0/eval_episode_0.mp4" "$OUT/rollout_k10.gif"
.venv/bin/python - "$OUT" <<'PY'
import json, sys
for k in (1, 10):
    o = json.load(open(f"{sys.argv[1]}/eval_k{k}/eval_info.json"))["overall"]
    print(f"flow_unet K={k}: success {o['pc_success']:.0f}%, avg max reward {o['avg_max_reward']:.3f} over {o['n_episodes']} episodes")
PY
echo "GIF: $OUT/rollout_k10.gif"
