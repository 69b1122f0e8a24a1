import numpy as np

from lerobot_flowpolicies.study.split_states import find_split_states, neighbour_chunks, split_score


def straight_episodes(directions: np.ndarray, length: int = 20, start: float = 0.0) -> tuple:
    """One episode per direction (2,): the agent starts at (start, 0) and its actions move it along it."""
    obs, actions = [], []
    for d in directions:
        path = np.array([start, 0.0]) + np.arange(length)[:, None] * d
        obs.append(path)
        actions.append(path + d)
    ends = np.cumsum([length] * len(directions))
    return np.concatenate(obs), np.concatenate(actions), ends


def test_neighbour_chunks_come_from_other_episodes_relative_to_the_agent():
    obs, actions, ends = straight_episodes(np.array([[1.0, 0.0]] * 5))
    chunks, dist = neighbour_chunks(obs, actions, ends, frame=3, k=4, horizon=8)
    assert chunks.shape == (4, 8, 2) and np.allclose(dist, 0)  # the same state in each other episode
    assert np.allclose(chunks[:, :, 0], np.arange(1, 9))  # each chunk walks +1 per step from the agent
    chunks, _ = neighbour_chunks(obs, actions, ends, frame=3, k=10, horizon=8)
    assert len(chunks) == 4  # its own episode is never a neighbour


def test_split_score_separates_two_routes_from_one():
    rng = np.random.default_rng(0)
    one_route = rng.normal(size=(16, 8, 2))
    two_routes = one_route + np.repeat([[10.0, 0.0], [-10.0, 0.0]], 8, axis=0)[:, None]
    assert split_score(two_routes, min_size=4) > 5 * split_score(one_route, min_size=4)
    lopsided = one_route.copy()
    lopsided[0] += 100.0  # an outlier is not a second route
    assert split_score(lopsided, min_size=4) == 0.0


def test_find_split_states_picks_the_state_where_demonstrations_go_two_ways():
    one_way = straight_episodes(np.array([[1.0, 0.2]] * 8), start=500.0)
    two_ways = straight_episodes(np.array([[0.0, 1.0], [0.0, -1.0]] * 4))
    obs = np.concatenate([one_way[0], two_ways[0]])
    actions = np.concatenate([one_way[1], two_ways[1]])
    ends = np.concatenate([one_way[2], one_way[2][-1] + two_ways[2]])
    picked = find_split_states(obs, actions, ends, n_states=1, k=6, horizon=4, stride=1)
    assert len(picked) == 1 and obs[picked[0]][0] == 0.0  # a state of the splitting episodes
