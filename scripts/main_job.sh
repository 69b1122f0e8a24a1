#!/usr/bin/env bash
# The main job (scripts/main_job.py): the study's flow_unet checkpoint (report/checkpoints/flow_unet: 20,000
# steps on the Push-T keypoints) evaluated with lerobot-eval at K = 1 and K = 10 network calls per action chunk,
# a GIF of a rollout, and a short lerobot-train of flow_unet that runs the training path end to end.
#   bash scripts/main_job.sh [EPISODES] [TRAIN_STEPS]      (defaults: 20 episodes per K, 100 training steps)
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 SDL_VIDEODRIVER=dummy
.venv/bin/python scripts/main_job.py --episodes "${1:-20}" --train-steps "${2:-100}"
