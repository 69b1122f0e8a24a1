import numpy as np
import pytest
import zarr

from lerobot_flowpolicies.datasets import pusht_zarr as converter
from lerobot_flowpolicies.datasets.pusht_replay import check_episode, place
from lerobot_flowpolicies.datasets.pusht_state import make_pusht_env, place_state, wall_distance
from lerobot_flowpolicies.datasets.pusht_zarr import PushTZarrError, convert, load_pusht_zarr


def test_tiny_dataset_structure(tiny_pusht, pusht_zarr):
    data = load_pusht_zarr(pusht_zarr)
    ends = data["episode_ends"][:3]
    assert tiny_pusht.num_episodes == 3 and tiny_pusht.num_frames == int(ends[-1])
    assert tiny_pusht.fps == 10
    features = tiny_pusht.meta.features
    assert features["observation.environment_state"]["shape"] == (16,)
    assert features["observation.state"]["shape"] == (2,) and features["action"]["shape"] == (2,)
    assert "observation.image" not in features
    frame = tiny_pusht[int(ends[0])]  # first frame of episode 1
    assert int(frame["episode_index"]) == 1 and int(frame["frame_index"]) == 0
    np.testing.assert_allclose(frame["observation.state"].numpy(), data["state"][ends[0], :2])
    np.testing.assert_allclose(frame["action"].numpy(), data["action"][ends[0]])
    assert frame["task"] == converter.PUSHT_TASK


def test_keypoints_equal_what_gym_pusht_shows_the_policy(tiny_pusht, pusht_zarr):
    """For recorded states, the stored keypoints equal the env's own `environment_state` observation."""
    data = load_pusht_zarr(pusht_zarr)
    env = make_pusht_env()
    for idx in (0, 57, 200, tiny_pusht.num_frames - 1):
        place_state(env, data["state"][idx])
        obs = env.get_obs()
        np.testing.assert_allclose(
            tiny_pusht[idx]["observation.environment_state"].numpy(), obs["environment_state"], rtol=1e-6
        )
        np.testing.assert_allclose(obs["agent_pos"], data["state"][idx, :2])
        np.testing.assert_allclose(env.block.position, data["state"][idx, 2:4], atol=1e-9)
    # gym-pusht's own reset_to_state places the block elsewhere (position before angle, then physics):
    place(env, data["state"][57], "set_state")
    moved = np.abs(env.get_obs()["environment_state"] - tiny_pusht[57]["observation.environment_state"].numpy()).max()
    assert moved > 1.0  # px of 512


def test_the_image_dataset_holds_the_features_of_lerobot_pusht_as_uint8_rgb(tmp_path, pusht_zarr):
    ds = convert(pusht_zarr, "flowpolicies/pusht_img_tiny", tmp_path / "img", with_images=True, max_episodes=1)
    data_features = {k for k in ds.meta.features if k.startswith(("observation", "action"))}
    assert data_features == {"observation.image", "observation.state", "action"}  # no keypoints
    image = ds[0]["observation.image"]
    assert tuple(image.shape) == (3, 96, 96) and 0.0 <= float(image.min()) <= float(image.max()) <= 1.0
    raw = np.asarray(load_pusht_zarr(pusht_zarr)["img"][0])
    np.testing.assert_allclose(image.permute(1, 2, 0).numpy() * 255, raw, atol=1.0)


def test_missing_and_malformed_zarr_are_one_clear_error(tmp_path):
    with pytest.raises(PushTZarrError, match="No Push-T zarr"):
        load_pusht_zarr(tmp_path / "nope.zarr")
    bad = zarr.open_group(str(tmp_path / "bad.zarr"), mode="w")
    bad.create_group("data")
    with pytest.raises(PushTZarrError, match="not a Diffusion Policy Push-T zarr"):
        load_pusht_zarr(tmp_path / "bad.zarr")


def test_cli_reports_bad_zarr(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        converter.main(["--zarr", str(tmp_path / "nope.zarr"), "--root", str(tmp_path / "out")])
    assert exc.value.code == 2 and "No Push-T zarr" in capsys.readouterr().err


def test_interrupted_conversion_leaves_no_complete_looking_output(tmp_path, pusht_zarr, monkeypatch):
    calls = {"n": 0}
    original = converter.LeRobotDataset.add_frame

    def failing_add_frame(self, frame):
        calls["n"] += 1
        if calls["n"] == 150:
            raise KeyboardInterrupt
        return original(self, frame)

    monkeypatch.setattr(converter.LeRobotDataset, "add_frame", failing_add_frame)
    root = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        convert(pusht_zarr, "flowpolicies/x", root, with_images=False, max_episodes=3)
    assert not root.exists() and list(tmp_path.iterdir()) == []


def test_existing_output_needs_overwrite(tiny_pusht, pusht_zarr):
    with pytest.raises(FileExistsError, match="--overwrite"):
        convert(pusht_zarr, "flowpolicies/pusht_tiny", tiny_pusht.root, with_images=False, max_episodes=1)


def test_replay_check_confirms_angle_first_placement(pusht_zarr):
    data = load_pusht_zarr(pusht_zarr)
    env = make_pusht_env()
    ends = data["episode_ends"]
    for ep in range(2):
        s, e = (0 if ep == 0 else ends[ep - 1]), ends[ep]
        check = check_episode(env, ep, data["state"][s:e], data["action"][s:e], np.asarray(data["img"][s:e]))
        assert check.image_error_angle_first < 0.6 < check.image_error_position_first
        assert check.replay_block_position_error_final < 1.0  # px of 512: the replay follows the recording
        assert check.set_state_replay_block_position_error_mean > 5 * check.replay_block_position_error_mean
        assert 0.5 < check.recorded_max_coverage < 0.95


def test_wall_distance_is_the_gap_between_the_block_and_the_nearest_wall():
    """The T in the middle is far from every wall; moved 20 px towards the right one, it is 20 px closer to it;
    moved until its box overlaps the wall's inner face, the gap is negative."""
    env = make_pusht_env()
    place_state(env, np.array([100.0, 100.0, 256.0, 256.0, 0.0]))
    assert wall_distance(env) > 100
    place_state(env, np.array([100.0, 100.0, 400.0, 256.0, 0.0]))
    near = wall_distance(env)
    place_state(env, np.array([100.0, 100.0, 420.0, 256.0, 0.0]))
    assert 0 < wall_distance(env) == pytest.approx(near - 20, abs=1e-6)
    place_state(env, np.array([100.0, 100.0, 420.0 + near, 256.0, 0.0]))
    assert wall_distance(env) < 0
