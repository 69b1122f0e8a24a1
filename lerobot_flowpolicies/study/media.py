"""GIFs from the rollout videos that lerobot-eval writes."""

from pathlib import Path

import imageio.v3 as iio
import numpy as np
from PIL import Image


def video_to_gif(video: str | Path, gif: str | Path, every: int = 2, fps: float = 10.0, size: int = 240) -> int:
    """Write every `every`-th frame of `video`, resized to `size` px, to `gif` played at `fps`; returns the
    number of frames written."""
    frames = [
        np.asarray(Image.fromarray(f).resize((size, size), Image.BILINEAR))
        for f in iio.imread(video, plugin="pyav")[::every]
    ]
    iio.imwrite(gif, np.stack(frames), duration=1000 * every / fps, loop=0)
    return len(frames)
