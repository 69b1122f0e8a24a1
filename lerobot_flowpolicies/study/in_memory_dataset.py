"""A LeRobotDataset's training windows gathered from tensors held in memory.

`LeRobotDataset.__getitem__` makes one Hugging Face datasets query per window, a large share of a keypoint
training step on CPUs (measured in report/report.md, section 3, "Training path"). `InMemoryWindows` holds the
non-visual columns as tensors and gathers each window with the same rules as LeRobot's `DatasetReader`
(indices clamped to the episode, `<key>_is_pad` where they fall outside it), returning the same item; every
other attribute is the wrapped dataset's, so lerobot-train's sampler, logging and checkpoints use it unchanged.
"""

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch.utils.data import Dataset


class InMemoryWindows(Dataset):
    def __init__(self, dataset: LeRobotDataset):
        if dataset.meta.camera_keys:
            raise ValueError(f"InMemoryWindows holds no images; {dataset.repo_id} has {dataset.meta.camera_keys}")
        if dataset.episodes is not None:
            raise ValueError("InMemoryWindows needs the whole dataset (dataset.episodes=None)")
        self.dataset = dataset
        self.delta_indices = {k: torch.tensor(v) for k, v in (dataset.reader.delta_indices or {}).items()}
        table = dataset.hf_dataset.with_format("numpy")
        self.columns = {name: torch.from_numpy(np.stack(table[name])) for name in table.column_names}
        episodes = dataset.meta.episodes
        self.episode_from = torch.as_tensor(episodes["dataset_from_index"])
        self.episode_to = torch.as_tensor(episodes["dataset_to_index"])
        self.tasks = list(dataset.meta.tasks.index)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, idx: int) -> dict:
        item = {name: column[idx] for name, column in self.columns.items()}
        episode = int(item["episode_index"])
        start, end = self.episode_from[episode], self.episode_to[episode]
        for key, deltas in self.delta_indices.items():
            query = idx + deltas
            item[key] = self.columns[key][query.clamp(start, end - 1)]
            item[f"{key}_is_pad"] = (query < start) | (query >= end)
        item["task"] = self.tasks[int(item["task_index"])]
        return item

    def __getattr__(self, name: str):
        return getattr(self.__dict__["dataset"], name)
