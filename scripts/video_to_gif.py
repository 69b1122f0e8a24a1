"""Turn an evaluation video written by lerobot-eval into a GIF: python scripts/video_to_gif.py IN.mp4 OUT.gif"""

import argparse

import imageio.v3 as iio


def video_to_gif(video: str, gif: str, every: int = 2, fps: float = 10.0) -> int:
    """Write every `every`-th frame of `video` to `gif`, played at `fps`; returns the frame count."""
    frames = iio.imread(video, plugin="pyav")[::every]
    iio.imwrite(gif, frames, duration=1000 * every / fps, loop=0)
    return len(frames)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("video")
    parser.add_argument("gif")
    parser.add_argument("--every", type=int, default=2, help="keep every N-th frame")
    args = parser.parse_args()
    print(f"{video_to_gif(args.video, args.gif, args.every)} frames -> {args.gif}")
