"""`lerobot-train`, with its training windows gathered from memory (`InMemoryWindows`).

    python -m lerobot_flowpolicies.study.train <the same arguments as lerobot-train>

Everything but the dataset object is lerobot-train's own code: config parsing, policy, processors,
optimizer and scheduler presets, the episode-aware sampler, accelerate, logging, checkpoints and
`--resume`; only the log's counts are written in full ("step:15200" where lerobot-train rounds to
"step:15K"), so that each line's step is known. For keypoint-only datasets; `lerobot-train` stays the
documented user path.
"""

import re

import lerobot.scripts.lerobot_train as lerobot_train
import lerobot.utils.logging_utils as logging_utils
from lerobot.datasets.factory import make_train_eval_datasets

from lerobot_flowpolicies.study.in_memory_dataset import InMemoryWindows

_LOG_LINE = re.compile(r"step:(\S+) .*?loss:(\S+) .*?updt_s:(\S+) data_s:(\S+)")


def parse_train_log(text: str) -> list[dict]:
    """The metrics lerobot-train logs every `log_freq` steps: step, loss, update and data seconds per step
    (means over the interval). lerobot-train's own step counts above 1000 are rounded ("15K")."""

    def step(s: str) -> int:
        return round(float(s.rstrip("K")) * (1000 if s.endswith("K") else 1))

    return [
        {"step": step(s), "loss": float(loss), "update_s": float(u), "data_s": float(d)}
        for s, loss, u, d in _LOG_LINE.findall(text)
    ]


def make_in_memory_datasets(cfg):
    dataset, eval_dataset = make_train_eval_datasets(cfg)
    return InMemoryWindows(dataset), eval_dataset


def log_counts_in_full() -> None:
    """Log step, sample and episode counts as integers instead of lerobot's rounded "15K"."""
    logging_utils.format_big_number = str


def main() -> None:
    lerobot_train.make_train_eval_datasets = make_in_memory_datasets
    log_counts_in_full()
    lerobot_train.main()


if __name__ == "__main__":
    main()
