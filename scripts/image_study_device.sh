#!/usr/bin/env bash
# The image study (scripts/image_study.py) on an offline GPU host that has PyTorch but not LeRobot. Gather the
# files here first (bash scripts/fetch_device_wheels.sh: .whl/av, .whl/rest, data/), bring the checkout with
# them to the host, and run there:
#   GIT_REVISION=<hash> OUT=<folder> bash scripts/image_study_device.sh
# It installs the wheels and this package (no dependencies) into /tmp/site and runs the study into $OUT:
# conversion of the 206 episodes with images, BUDGET_S=180 s of training (a 40-step warm-up, then diffusion
# and flow_unet for the same number of steps), the four settings' latencies and their evaluations on
# EPISODES=25 episodes each (300 env steps). GIT_REVISION records the revision where the copy has no .git.
# Where the files must arrive in parts, bring .whl/av first and run with --install-only, then the rest and
# run again: what is installed stays in /tmp/site while the host lives.
set -euo pipefail
cd "$(dirname "$0")/.."
SITE=/tmp/site
export PYTHONPATH=$SITE PATH=$SITE/bin:$PATH HF_HUB_OFFLINE=1 SDL_VIDEODRIVER=dummy PYTHONUNBUFFERED=1
install() { python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" "$@"; }

shopt -s nullglob
av=(.whl/av/*.whl)
rest=(.whl/rest/*.whl)
[ ${#av[@]} -eq 0 ] || install "${av[@]}"
if [ ${#rest[@]} -gt 0 ]; then
  install .whl/rest/setuptools-*.whl  # this package's build backend: setuptools >= 77
  # one pip call for the rest and this package: a later --target install would replace $SITE/bin, and with it
  # lerobot's console scripts
  install --no-build-isolation "${rest[@]}" .
fi
if [ "${1:-}" = "--install-only" ]; then
  exit 0
fi
if ! python3 -c "import av, lerobot, lerobot_flowpolicies" 2>/dev/null; then
  echo "error: PyAV, LeRobot or this package is missing from $SITE: bring .whl/ (scripts/fetch_device_wheels.sh)" >&2
  exit 2
fi
python3 -m pip list 2>/dev/null | grep -iE '^(torch|torchvision|numpy|pandas|pyarrow|fsspec|huggingface.hub|accelerate|opencv)' || true
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true

python3 scripts/image_study.py --zarr data/pusht/pusht_cchi_v7_replay.zarr --device cuda --out "$OUT" \
  --work /tmp/image_study --time-budget-s "${BUDGET_S:-180}" --eval-episodes "${EPISODES:-25}" 2>&1 |
  tee "$OUT/study.log"
