"""Run a console script with the Hugging Face Hub replaced, at the network boundary, by a local folder.

    python tests/offline_hub.py HUB_DIR lerobot-train ARGS...

LeRobot publishes a policy, its train config, its model card and its processors through two calls,
`HfApi.create_repo` and `HfApi.upload_folder`. Here the first only names the repository and the second copies
what it was given to upload (after the same allow and ignore patterns) to HUB_DIR/<repo_id>/, so that the
published folder can be loaded back with `--policy.path=HUB_DIR/<repo_id>`.
"""

import shutil
import sys
from importlib.metadata import entry_points
from pathlib import Path
from types import SimpleNamespace

from huggingface_hub import HfApi
from huggingface_hub.utils import filter_repo_objects


def offline_hub(hub: Path) -> None:
    def create_repo(self, repo_id: str, **kwargs) -> SimpleNamespace:
        return SimpleNamespace(repo_id=repo_id)

    def upload_folder(self, *, repo_id, folder_path, allow_patterns=None, ignore_patterns=None, **kwargs):
        folder, target = Path(folder_path), hub / repo_id
        files = [str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()]
        for name in filter_repo_objects(files, allow_patterns=allow_patterns, ignore_patterns=ignore_patterns):
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(folder / name, target / name)
        return SimpleNamespace(repo_url=SimpleNamespace(url=target.as_uri()))

    HfApi.create_repo = create_repo
    HfApi.upload_folder = upload_folder


def main() -> None:
    hub, script, *args = sys.argv[1:]
    offline_hub(Path(hub).resolve())
    (entry,) = entry_points(group="console_scripts", name=script)
    sys.argv = [script, *args]
    entry.load()()


if __name__ == "__main__":
    main()
