"""Figures for the toy study (matplotlib, Agg)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch
from torch import Tensor


def plot(
    source: Tensor,
    target: Tensor,
    generated: Tensor,
    trajectories: Tensor | None,
    title: str,
    path: Path,
    n_trajectories: int = 150,
) -> None:
    """Source, target and generated points side by side, with a subset of trajectories (K+1, N, 2)."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharex=True, sharey=True)
    axes[0].scatter(*source.T, s=2, c="tab:gray", alpha=0.5)
    axes[0].set_title("source x0 ~ N(0, I)")
    axes[1].scatter(*target.T, s=2, c="tab:green", alpha=0.5)
    axes[1].set_title("target x1")
    axes[2].scatter(*target.T, s=2, c="tab:green", alpha=0.15, label="target")
    if trajectories is not None:
        traj = trajectories[:, :n_trajectories].numpy()
        axes[2].plot(traj[:, :, 0], traj[:, :, 1], c="tab:blue", lw=0.4, alpha=0.35)
    axes[2].scatter(*generated.T, s=2, c="tab:red", alpha=0.6, label="generated")
    axes[2].set_title(title)
    axes[2].legend(loc="lower right", fontsize=8, markerscale=4)
    for ax in axes:
        ax.set_aspect("equal")
    lim = float(max(target.abs().max(), 3.0)) * 1.25
    axes[0].set(xlim=(-lim, lim), ylim=(-lim, lim))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_w2_vs_nfe(curves: dict[str, list[tuple[int, float]]], floor: dict, path: Path) -> None:
    """Each method's fixed-x0 W2 against NFE, over the perfect sampler's `floor` (run.finite_sample_floor:
    its mean W2, shaded ± the sd over its draws, the spread of any one draw's W2)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, points in curves.items():
        nfe, w2 = zip(*points, strict=True)
        ax.plot(nfe, w2, marker="o", ms=4, label=name, ls="-" if len(nfe) > 1 else "none")
    label = f"floor: perfect sampler, finite sample (mean ± sd of {floor['draws']} draws)"
    ax.axhline(floor["w2"], color="k", ls="--", lw=1, label=label)
    ax.axhspan(floor["w2"] - floor["w2_sd"], floor["w2"] + floor["w2_sd"], color="k", alpha=0.1, lw=0)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="NFE (network calls per sample)",
        ylabel="W2 to the target points",
        title="W2 vs sampling steps (fixed x0)",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_minibatch_study(rows: list[dict], path: Path) -> None:
    sizes = [r["batch_size"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    axes[0].plot(sizes, [r["coupling_cost"] for r in rows], marker="o", label="minibatch plans")
    axes[0].axhline(rows[-1]["coupling_cost"], color="k", ls="--", lw=1, label="global plan (all points)")
    axes[0].set(xscale="log", xlabel="OT batch size", ylabel="mean ||x0 - x1||^2 of the pairs", title="transport cost")
    axes[0].legend(fontsize=8)
    ax = axes[1]
    trained = [r for r in rows if r.get("w2_1_step") is not None]
    ax.plot([r["batch_size"] for r in trained], [r["w2_1_step"] for r in trained], marker="o", label="1 step")
    ax.plot(
        [r["batch_size"] for r in trained],
        [r["w2_1000_steps"] for r in trained],
        marker="s",
        label="1000 steps",
    )
    ax.set(
        xscale="log",
        xlabel="OT batch size of the training coupling",
        ylabel="W2",
        title="flow trained on that coupling",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_map_grid(noise_grid: Tensor, mapped: Tensor, target: Tensor, path: Path) -> None:
    """How a one-step map moves a regular grid of noise (G, G, 2): lines stay connected if it is a smooth map."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.3))
    for ax, grid, title in (
        (axes[0], noise_grid, "noise grid"),
        (axes[1], mapped, "its image under our one-step map"),
    ):
        g = grid.numpy()
        ax.plot(g[:, :, 0], g[:, :, 1], c="tab:blue", lw=0.4)
        ax.plot(g[:, :, 0].T, g[:, :, 1].T, c="tab:blue", lw=0.4)
        ax.set_title(title)
        ax.set_aspect("equal")
    axes[1].scatter(*target.T, s=4, c="tab:green", alpha=0.6, zorder=3, label="target points")
    axes[1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def grid(lim: float = 2.5, n: int = 41) -> Tensor:
    """(n, n, 2) a regular grid of points over [-lim, lim]^2."""
    ticks = torch.linspace(-lim, lim, n)
    return torch.stack(torch.meshgrid(ticks, ticks, indexing="xy"), dim=-1)
