"""Dataset states where the human demonstrations split: similar states, from different episodes, whose
next action chunks go two different ways."""

import numpy as np
from scipy.cluster.vq import kmeans2


def episode_of(episode_ends: np.ndarray, frames: np.ndarray | int) -> np.ndarray | int:
    """The episode index of each frame, given each episode's exclusive end index (E,)."""
    return np.searchsorted(episode_ends, frames, side="right")


def neighbour_chunks(
    obs: np.ndarray, actions: np.ndarray, episode_ends: np.ndarray, frame: int, k: int, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """The `k` episodes (other than the frame's own) with the state nearest to obs[frame], one state each.

    Args:
        obs: (N, D) observations, every episode's frames contiguous. actions: (N, A) actions.
        episode_ends: (E,) exclusive end index of each episode. frame: the query index.
        k: episodes to take. horizon: actions per chunk.
    Returns:
        chunks: (k, horizon, A) the next `horizon` actions of each neighbour minus its own obs[:, :A] (the
        agent position), and distances: (k,) its distance to obs[frame].
    """
    starts = np.concatenate([[0], episode_ends[:-1]])
    last = episode_ends - horizon  # a chunk must fit in its episode
    dist = np.linalg.norm(obs - obs[frame], axis=1)
    episode = episode_of(episode_ends, frame)
    best = np.array([s + np.argmin(dist[s : max(e, s + 1)]) for s, e in zip(starts, last, strict=True)])
    order = np.argsort(dist[best])
    chosen = best[order[order != episode][:k]]
    offsets = chosen[:, None] + np.arange(horizon)
    agent = obs[chosen, None, : actions.shape[1]]
    return actions[offsets] - agent, dist[chosen]


def split_score(chunks: np.ndarray, min_size: int, seed: int = 0) -> float:
    """How cleanly `chunks` (k, horizon, A) fall into two groups: the distance between the two 2-means centres
    divided by the RMS distance of the chunks to their own centre; 0 if a group has < `min_size` chunks."""
    flat = chunks.reshape(len(chunks), -1).astype(np.float64)
    if np.ptp(flat, axis=0).max() == 0:  # identical chunks: nothing to split
        return 0.0
    centres, labels = kmeans2(flat, 2, seed=seed, minit="++")
    if min(np.bincount(labels, minlength=2)) < min_size:
        return 0.0
    within = np.sqrt(((flat - centres[labels]) ** 2).sum(1).mean())
    return float(np.linalg.norm(centres[0] - centres[1]) / max(within, 1e-9))


def find_split_states(
    obs: np.ndarray,
    actions: np.ndarray,
    episode_ends: np.ndarray,
    n_states: int = 3,
    k: int = 16,
    horizon: int = 8,
    stride: int = 10,
) -> list[int]:
    """The `n_states` frames (every `stride`-th frame a candidate, one per episode) whose `k` nearest
    demonstrations split most cleanly (split_score, each group at least k // 4 chunks), among the candidates
    whose neighbours are closer than the median candidate's. Shapes as in neighbour_chunks."""
    candidates = np.arange(0, len(obs), stride)
    found = [neighbour_chunks(obs, actions, episode_ends, f, k, horizon) for f in candidates]
    closeness = np.array([d.mean() for _, d in found])
    close_enough = closeness <= np.median(closeness)
    scores = np.array([split_score(c, k // 4) if ok else 0.0 for (c, _), ok in zip(found, close_enough, strict=True)])
    episodes = episode_of(episode_ends, candidates)
    picked: list[int] = []
    picked_episodes: set[int] = set()
    for i in np.argsort(-scores):
        if scores[i] == 0 or len(picked) == n_states:
            break
        if episodes[i] not in picked_episodes:
            picked.append(int(candidates[i]))
            picked_episodes.add(int(episodes[i]))
    return picked
