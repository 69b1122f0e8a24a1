"""The Push-T study, resumable: train every policy on the same budget, evaluate every setting, write results.

    python scripts/pusht_study.py [--policies diffusion regression_unet ...] [--steps 20000]

What it trains and evaluates, and where it writes, is `lerobot_flowpolicies.study.runner.Study`: checkpoints
under outputs/pusht_study/ (not committed), results in report/results/pusht/ and GIFs in report/gifs/ as they
arrive. A run cut off resumes from its last checkpoint; whatever exists is skipped.
`touch outputs/pusht_study/PAUSE` pauses training (not counted in its wall time) until the file is removed.

Every run trains with seed 1000; the repeats of `settings.REPEATS` with their own seeds. An equal-wall-time run
(`settings.EQUAL_WALL`) trains for the steps that report/results/benchmark_cpu.json's step times give it.
The runner commits nothing; commit its results afterwards, e.g.
`git add report/results report/gifs && git commit -m "Push-T study: ..."`.
"""

import argparse
from pathlib import Path

from lerobot_flowpolicies.study.runner import Study
from lerobot_flowpolicies.study.settings import TRAININGS

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", nargs="+", default=list(TRAININGS), choices=list(TRAININGS))
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args(argv)
    Study.in_repo(REPO).run(args.policies, args.steps)


if __name__ == "__main__":
    main()
