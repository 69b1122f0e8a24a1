#!/usr/bin/env bash
# Gather, here, what the image study needs on an offline GPU host with PyTorch but no LeRobot (see
# scripts/image_study_device.sh and README "The image study on a GPU"):
#   .whl/av/    PyAV: lerobot.datasets imports it; 40 MB, kept apart so that it can be brought on its own
#   .whl/rest/  lerobot and the other packages that a PyTorch GPU image (CUDA, torch, torchvision, numpy,
#               pandas, pyarrow, huggingface-hub, accelerate, opencv) lacks, at the versions of .venv (what the
#               tests ran), POT excepted; and setuptools, to build this package there
#   data/pusht/pusht_cchi_v7_replay.zarr
#               the replay buffer's img, state, action and episode_ends (what the converter reads), the
#               images stored as uint8: the same values (whole numbers 0-255), 4 MB instead of 30
#   bash scripts/fetch_device_wheels.sh      (needs PyPI and .venv; PUSHT_ZARR to point at another zarr)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
ZARR=${PUSHT_ZARR:-../shared/data/pusht/pusht_cchi_v7_replay.zarr}
DEVICE_ZARR=data/pusht/pusht_cchi_v7_replay.zarr
# the device has torch, torchvision, numpy, pandas, pyarrow, huggingface-hub, accelerate, opencv-python-headless,
# pillow, imageio, scipy, einops, safetensors, ...; these it lacks (cffi: pymunk's; fsspec: datasets pins <=2026.2)
MISSING=(lerobot datasets dill multiprocess fsspec draccus mergedeep toml termcolor gymnasium farama-notifications
  gym-pusht pymunk cffi shapely pygame diffusers zarr numcodecs donfig google-crc32c msgspec setuptools)
# POT 0.9.7's wheel is 33 MB (a 175 MB bsp module); 0.9.6 has ot.dist and ot.emd, all we use, in 1.5 MB
POT=pot==0.9.6.post1

download() {  # download DIR REQUIREMENT...: the device README's command
  rm -rf "$1"
  "$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_24_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
    -d "$1" "${@:2}"
}
pins() {  # NAME... -> NAME==VERSION as installed in .venv
  "$PY" -c 'import sys; from importlib.metadata import version; print(*(f"{n}=={version(n)}" for n in sys.argv[1:]))' "$@"
}

download .whl/av "$(pins av)"
# shellcheck disable=SC2046  # one word per requirement
download .whl/rest $(pins "${MISSING[@]}") "$POT"

rm -rf "$DEVICE_ZARR"
"$PY" - "$ZARR" "$DEVICE_ZARR" <<'PY'
import sys

import numcodecs
import numpy as np
import zarr

src = zarr.open_group(sys.argv[1], mode="r")
dst = zarr.open_group(sys.argv[2], mode="w", zarr_format=2)
img = src["data/img"]
out = dst.create_array(
    "data/img", shape=img.shape, chunks=img.chunks, dtype="uint8", compressors=numcodecs.Blosc("zstd", 9)
)
for i in range(0, img.shape[0], img.chunks[0]):
    chunk = img[i : i + img.chunks[0]]
    if not (np.array_equal(chunk, chunk.round()) and chunk.min() >= 0 and chunk.max() <= 255):
        raise SystemExit(f"data/img frames {i}+ are not whole numbers in 0..255: uint8 would change them")
    out[i : i + img.chunks[0]] = chunk.astype(np.uint8)
for key in ("data/state", "data/action", "meta/episode_ends"):
    dst.create_array(key, data=src[key][:], chunks=src[key].chunks)
PY

du -sb .whl/av .whl/rest "$DEVICE_ZARR"
echo "the checkout's tracked and untracked, not ignored files: $(git ls-files -co --exclude-standard -z | du -cb --files0-from=- | tail -1 | cut -f1) bytes"
