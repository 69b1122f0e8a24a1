#!/usr/bin/env bash
# Set up lerobot-flowpolicies on a new machine, then run the main job (scripts/main_job.sh).
#   bash scripts/setup.sh            # venv (.venv) + install + convert the shared Push-T zarr + main job
#   bash scripts/setup.sh --no-run   # venv and install only, no conversion or main job (what CI does)
# Environment: PYTHON=/path/to/python3.12 to choose the interpreter; PUSHT_ZARR to point at the zarr.
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
START=$SECONDS

find_python() {
  local candidates=("${PYTHON:-}" python3.13 python3.12 python3)
  if command -v pyenv >/dev/null 2>&1; then
    candidates+=("$(pyenv root)"/versions/3.1[2-9]*/bin/python3)
  fi
  for py in "${candidates[@]}"; do
    [ -n "$py" ] || continue
    if "$py" -c 'import sys; sys.exit(sys.version_info < (3, 12))' >/dev/null 2>&1; then
      command -v "$py" || echo "$py"
      return 0
    fi
  done
  return 1
}

if [ ! -x .venv/bin/python ]; then
  if ! PY=$(find_python); then
    echo "error: lerobot 0.6 needs Python >= 3.12 and none was found (tried \$PYTHON, python3.13, python3.12," >&2
    echo "       python3 and pyenv's versions). Install one, or set PYTHON=/path/to/python3.12." >&2
    exit 1
  fi
  echo "Using $PY ($("$PY" --version))"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"

# torchcodec is installed by lerobot[dataset] but needs system FFmpeg libraries; where it cannot load,
# LeRobot prints a long traceback on every import before falling back to pyav. Remove it there.
if .venv/bin/python -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('torchcodec') is None)" \
  && ! .venv/bin/python -c "import torchcodec" >/dev/null 2>&1; then
  echo "torchcodec cannot load FFmpeg here: uninstalling it, LeRobot decodes video with pyav instead"
  .venv/bin/python -m pip uninstall -y -q torchcodec
fi

if [ "${1:-}" = "--no-run" ]; then
  echo "Set up in $((SECONDS - START)) s"
  exit 0
fi
ZARR=${PUSHT_ZARR:-../shared/data/pusht/pusht_cchi_v7_replay.zarr}
LEROBOT_HOME=$(.venv/bin/python -c "from lerobot.utils.constants import HF_LEROBOT_HOME; print(HF_LEROBOT_HOME)")
if [ ! -d "$LEROBOT_HOME/flowpolicies/pusht_keypoints" ]; then
  .venv/bin/lerobot-flowpolicies-convert-pusht --zarr "$ZARR" --no-images
fi
bash scripts/main_job.sh
echo "scripts/setup.sh finished in $((SECONDS - START)) s (set-up, conversion and main job)"
