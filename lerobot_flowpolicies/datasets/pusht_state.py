"""Recorded Push-T states placed in gym-pusht's simulator, the way the data was recorded.

A state is `[agent_x, agent_y, block_x, block_y, block_angle]`, where (block_x, block_y) is the
block body's *origin* (what `env.block.position` reads). pymunk rotates a body about its centre of
gravity, which for the T is not the origin: setting the angle after the position moves the origin.
gym-pusht's `_set_state` sets position, then angle, then steps the physics; we set the angle first
and the position last, so the origin lands exactly on the recorded value, and we do not step.
scripts/validate_pusht_replay.py compares the orders against the recorded images
(report/results/pusht_replay.json; report/report.md, section 1).
"""

import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)
import gymnasium as gym
import numpy as np
from gym_pusht.envs.pusht import PushTEnv


def make_pusht_env(obs_type: str = "environment_state_agent_pos", **kwargs) -> PushTEnv:
    """An unwrapped, reset gym-pusht env (96x96 observations, as in LeRobot's `pusht` env)."""
    env = gym.make("gym_pusht/PushT-v0", obs_type=obs_type, **kwargs).unwrapped
    env.reset(seed=0)
    return env


def place_state(env: PushTEnv, state: np.ndarray, angle_first: bool = True) -> None:
    """Put agent and block at a recorded state (5,). `angle_first=False` reproduces gym-pusht's order."""
    env.agent.position = tuple(state[:2])
    env.agent.velocity = (0.0, 0.0)
    env.block.velocity, env.block.angular_velocity = (0.0, 0.0), 0.0
    if angle_first:
        env.block.angle = float(state[4])
        env.block.position = tuple(state[2:4])
    else:
        env.block.position = tuple(state[2:4])
        env.block.angle = float(state[4])
    for shape in env.space.shapes:  # refresh the world-space vertices that rendering reads (else: last step's)
        shape.cache_bb()


def keypoints(env: PushTEnv) -> np.ndarray:
    """(16,) the T's keypoints exactly as gym-pusht emits them as `environment_state`."""
    return env.get_keypoints(env._block_shapes).flatten().astype(np.float32)


def coverage(env: PushTEnv) -> float:
    """The fraction of the goal covered by the block: gym-pusht's success measure (success at > 0.95)."""
    return float(env._get_coverage())


WALL_INNER_FACES = (7.0, 504.0)  # gym-pusht's wall segments lie at 5 and 506 px, 2 px thick


def wall_distance(env: PushTEnv) -> float:
    """Pixels between the block's bounding box and the nearest wall's inner face (0: touching)."""
    low, high = WALL_INNER_FACES
    boxes = [shape.cache_bb() for shape in env._block_shapes]
    return min(min(b.left - low, b.bottom - low, high - b.right, high - b.top) for b in boxes)
