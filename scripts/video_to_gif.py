"""Turn an evaluation video written by lerobot-eval into a GIF: python scripts/video_to_gif.py IN.mp4 OUT.gif"""

import argparse

from lerobot_flowpolicies.study.media import video_to_gif

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("video")
    parser.add_argument("gif")
    parser.add_argument("--every", type=int, default=2, help="keep every N-th frame")
    parser.add_argument("--size", type=int, default=240, help="output width and height in pixels")
    args = parser.parse_args()
    print(f"{video_to_gif(args.video, args.gif, args.every, size=args.size)} frames -> {args.gif}")
