"""Where a result was measured: the machine, in words, and the git revision, as the study scripts record them."""

import os
import platform
import shutil
import subprocess
from pathlib import Path

import torch


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what `platform` reports (e.g. "x86_64")."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def usable_cpu_cores() -> int:
    """The logical CPU cores this process may run on (its CPU affinity where the OS has one), else all."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def cuda_gpus() -> str:
    """The CUDA GPUs torch sees, e.g. "1 x NVIDIA H100 80GB HBM3", or "no GPU"."""
    if not torch.cuda.is_available():
        return "no GPU"
    names = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
    return ", ".join(f"{names.count(name)} x {name}" for name in dict.fromkeys(names))


def describe_machine(torch_threads: int | None = None) -> str:
    """CPU model (architecture, OS, the vector kernels torch runs on it), usable cores, the torch threads a script
    pinned (if given) and the CUDA GPUs, e.g. "AMD EPYC (x86_64, Linux, AVX512), 2 CPU cores, 2 torch threads, no
    GPU": one model name may cover CPUs whose kernels round differently."""
    kernels = torch.backends.cpu.get_cpu_capability()
    cpu = f"{cpu_model()} ({platform.machine()}, {platform.system()}, {kernels}), {usable_cpu_cores()} CPU cores"
    threads = "" if torch_threads is None else f", {torch_threads} torch thread{'' if torch_threads == 1 else 's'}"
    return f"{cpu}{threads}, {cuda_gpus()}"


def git_revision(repo: Path) -> str | None:
    """HEAD of the checkout at `repo`, else $GIT_REVISION (for a copy without .git), else None."""
    if shutil.which("git"):
        proc = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=repo)
        if proc.returncode == 0:
            return proc.stdout.strip()
    return os.environ.get("GIT_REVISION")
