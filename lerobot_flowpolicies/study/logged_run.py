"""A command run with its output in a log file: the study's scripts run lerobot-train and lerobot-eval this way."""

import subprocess
import time
from pathlib import Path


def run_logged(cmd: list[str], log: Path, cwd: Path, env: dict[str, str]) -> float:
    """Run `cmd` in `cwd` with `env`, its output in `log`; its wall time in seconds. Exits with the log's tail if
    it fails."""
    start = time.perf_counter()
    with open(log, "w") as f:
        code = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=cwd).returncode
    if code != 0:
        raise SystemExit(f"{cmd[0]} failed (exit {code}):\n{log.read_text()[-3000:]}\nfull log: {log}")
    return time.perf_counter() - start
