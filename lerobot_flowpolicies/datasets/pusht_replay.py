"""Check the recorded Push-T demonstrations against gym-pusht: placement, replay and coverage.

For one episode, with the recorded states (T, 5), actions (T, 2) and images (T, 96, 96, 3):
- image error: mean absolute pixel difference between gym-pusht's 96x96 render of a recorded state and
  the recorded image, for angle-first placement and for gym-pusht's own `_set_state` order;
- replay: from the recorded start state, step the recorded actions open-loop and measure how far the
  block drifts from the recorded block pose;
- coverage: the best coverage the demonstration itself reaches (recorded states) and the replay reaches.
"""

from dataclasses import asdict, dataclass

import numpy as np
from gym_pusht.envs.pusht import PushTEnv

from lerobot_flowpolicies.datasets.pusht_state import coverage, place_state


@dataclass
class EpisodeCheck:
    episode_index: int
    length: int
    image_error_angle_first: float
    image_error_position_first: float
    image_error_set_state: float
    recorded_max_coverage: float
    replay_max_coverage: float
    replay_block_position_error_mean: float
    replay_block_position_error_final: float
    replay_block_angle_error_mean_deg: float
    set_state_replay_block_position_error_mean: float
    set_state_replay_block_position_error_final: float

    def to_dict(self) -> dict:
        return asdict(self)


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


ORDERS = ("angle_first", "position_first", "set_state")


def place(env: PushTEnv, state: np.ndarray, order: str) -> None:
    """Put a recorded state into `env` in one of three ways:
    - angle_first: ours (`place_state`), exact whatever the env held before;
    - set_state: gym-pusht's public path, `reset(options={"reset_to_state": state})`: fresh bodies, then
      position, angle and one physics step;
    - position_first: fresh bodies, then position and angle, without the physics step.
    """
    if order == "angle_first":
        place_state(env, state)
    elif order == "set_state":
        env.reset(options={"reset_to_state": state})
    elif order == "position_first":
        env._setup()
        place_state(env, state, angle_first=False)
    else:
        raise ValueError(f"unknown order {order!r}; choose one of {ORDERS}")


def replay(
    env: PushTEnv, states: np.ndarray, actions: np.ndarray, order: str
) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Step the recorded actions open-loop from the recorded start state placed in `order`.

    Returns the block position error (px) and angle error (rad) against the recorded states at each
    step after the first, each (T-1,) (or (1,) zeros for a one-frame episode), and the coverage per step.
    """
    place(env, states[0], order)
    pose, cov = [], []
    for action in actions[:-1]:
        env.step(action)
        pose.append([*env.block.position, env.block.angle])
        cov.append(coverage(env))
    if not pose:
        return np.zeros(1), np.zeros(1), cov
    pose = np.asarray(pose)
    return np.linalg.norm(pose[:, :2] - states[1:, 2:4], axis=1), _angle_diff(pose[:, 2], states[1:, 4]), cov


def image_error(env: PushTEnv, state: np.ndarray, image: np.ndarray, order: str) -> float:
    """Mean |render - recorded| in [0, 255] at one recorded state placed by `place(env, state, order)`."""
    place(env, state, order)
    return float(np.abs(env._render().astype(np.float32) - image.astype(np.float32)).mean())


def check_episode(
    env: PushTEnv,
    episode_index: int,
    states: np.ndarray,
    actions: np.ndarray,
    images: np.ndarray,
    n_image_frames: int = 8,
) -> EpisodeCheck:
    frames = np.linspace(0, len(states) - 1, min(n_image_frames, len(states))).round().astype(int)
    errors = {
        order: float(np.mean([image_error(env, states[i], images[i], order) for i in frames])) for order in ORDERS
    }

    recorded_cov = []
    for state in states:
        place_state(env, state)
        recorded_cov.append(coverage(env))

    pos_err, ang_err, replay_cov = replay(env, states, actions, "angle_first")
    set_state_pos_err, _, _ = replay(env, states, actions, "set_state")
    return EpisodeCheck(
        episode_index=episode_index,
        length=len(states),
        image_error_angle_first=errors["angle_first"],
        image_error_position_first=errors["position_first"],
        image_error_set_state=errors["set_state"],
        recorded_max_coverage=float(np.max(recorded_cov)),
        replay_max_coverage=float(np.max(replay_cov, initial=recorded_cov[0])),
        replay_block_position_error_mean=float(pos_err.mean()),
        replay_block_position_error_final=float(pos_err[-1]),
        replay_block_angle_error_mean_deg=float(np.degrees(ang_err.mean())),
        set_state_replay_block_position_error_mean=float(set_state_pos_err.mean()),
        set_state_replay_block_position_error_final=float(set_state_pos_err[-1]),
    )
