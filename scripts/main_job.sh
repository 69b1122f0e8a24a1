#!/usr/bin/env bash
# The main job: the study's flow_unet checkpoint (report/checkpoints/flow_unet: 20,000 steps on the Push-T
# keypoints) evaluated with lerobot-eval at K = 1 and K = 10 network calls per action chunk, a GIF of a
# rollout, and a short lerobot-train of flow_unet that runs the training path end to end.
#   bash scripts/main_job.sh [EPISODES] [TRAIN_STEPS]      (defaults: 20 episodes per K, 100 training steps)
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 SDL_VIDEODRIVER=dummy
EPISODES=${1:-20}
STEPS=${2:-100}
POLICY=report/checkpoints/flow_unet
OUT=outputs/main_job
rm -rf "$OUT" && mkdir -p "$OUT"
for k in 1 10; do
  echo "== lerobot-eval: $POLICY at K = $k, $EPISODES episodes"
  .venv/bin/lerobot-eval --policy.path="$POLICY" --policy.num_inference_steps=$k --env.type=pusht \
    --env.obs_type=environment_state_agent_pos --eval.n_episodes="$EPISODES" --eval.batch_size="$EPISODES" \
    --eval.use_async_envs=false --seed=100000 --output_dir="$OUT/eval_k$k" >"$OUT/eval_k$k.log" 2>&1 \
    || { tail -20 "$OUT/eval_k$k.log"; exit 1; }
done
echo "== lerobot-train: flow_unet for $STEPS steps"
.venv/bin/lerobot-train --config_path=configs/pusht_keypoints_cpu.json --policy.type=flow_unet --steps="$STEPS" \
  --save_freq="$STEPS" --log_freq=$((STEPS / 4 > 0 ? STEPS / 4 : 1)) --output_dir="$OUT/train" >"$OUT/train.log" 2>&1 \
  || { tail -20 "$OUT/train.log"; exit 1; }
.venv/bin/python scripts/main_job_summary.py "$OUT"
