"""Training samples cut from real (TFDS-written) fixture episodes."""

from collections import Counter

import numpy as np
import pytest

from xembody.config import ConfigError, from_dict
from xembody.data.episode import DataError
from xembody.data.index import DatasetIndex
from xembody.data.registry import get_spec
from xembody.data.sampling import SamplingConfig, draw_sample
from xembody.data.transforms import center_crop_box, history_indices, preprocess_image

CFG = SamplingConfig(context=3, chunk_size=8, goal_min=4, goal_max=8, goal_mask_prob=0.3,
                     image_size=(32, 32), short_episodes="keep")


@pytest.fixture(scope="module")
def bridge():
    from tests.conftest import FIXTURES
    return DatasetIndex(get_spec("bridge"), FIXTURES / "rlds/bridge/0.1.0", use_cache=False)


def test_history_is_oldest_first_with_the_first_frame_repeated():
    assert history_indices(1, 3) == [0, 0, 0, 1]
    assert history_indices(7, 3) == [4, 5, 6, 7]
    assert history_indices(0, 0) == [0]


def test_sample_frames_goal_actions_and_labels(bridge):
    entry = bridge.entries["train"][0]  # 12 steps
    episode = bridge.episode(entry)
    for t in (0, 2, 9, 10):
        rng = np.random.default_rng(t)
        s = draw_sample(bridge, entry, t, rng, CFG)
        camera = bridge.spec.cameras[int(s["camera_id"])].key
        assert camera in entry.cameras
        frames = episode.images[camera]
        for slot, i in enumerate(history_indices(t, 3)):
            np.testing.assert_array_equal(s["obs"][slot], preprocess_image(frames[i], (32, 32)))
        g = int(s["goal_index"])
        assert min(t + 4, 11) <= g <= min(t + 8, 11)
        np.testing.assert_array_equal(s["goal"], preprocess_image(frames[g], (32, 32)))
        assert s["distance"] == g - t and s["distance"].dtype == np.float32
        raw, pad = entry.actions.chunk(t, 8)
        np.testing.assert_array_equal(s["actions"], bridge.stats.normalize(raw))
        np.testing.assert_array_equal(s["action_pad"], np.arange(t, t + 8) >= 12)
        assert s["obs"].shape == (4, 32, 32, 3) and s["obs"].dtype == np.uint8
    # bridge: action dims 0..5 are the raw deltas divided by the robust scale, gripper 1 -> -1 (open)
    first = episode.steps["action"][0]
    s = draw_sample(bridge, entry, 0, np.random.default_rng(0), CFG)
    np.testing.assert_allclose(s["actions"][0, :6], np.clip(first[:6] / bridge.stats.scale[:6], -1, 1),
                               rtol=1e-5)
    assert s["actions"][0, 6] == -1.0


def test_camera_is_drawn_per_sample_and_respects_availability(bridge):
    entry = bridge.entries["train"][1]  # has_image_2 is false in this episode
    assert entry.cameras == ("observation/image_0", "observation/image_1")
    used = Counter(int(draw_sample(bridge, entry, 1, np.random.default_rng(i), CFG)["camera_id"])
                   for i in range(200))
    assert set(used) == {0, 1} and min(used.values()) > 60  # both views, from ONE dataset and episode


def test_goal_mask_rate_and_determinism(bridge):
    entry = bridge.entries["train"][2]
    masks = [bool(draw_sample(bridge, entry, 3, np.random.default_rng(i), CFG)["goal_mask"])
             for i in range(400)]
    assert 0.22 < np.mean(masks) < 0.38
    a = draw_sample(bridge, entry, 5, np.random.default_rng(7), CFG)
    b = draw_sample(bridge, entry, 5, np.random.default_rng(7), CFG)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_aspect_preserving_resize_center_crops():
    image = np.zeros((36, 48, 3), dtype=np.uint8)
    image[:, :6] = 255  # a band on the left edge that the square crop removes
    assert center_crop_box(36, 48, 64, 64) == (6, 0, 42, 36)
    out = preprocess_image(image, (64, 64))
    assert out.shape == (64, 64, 3) and out.max() == 0
    tall = preprocess_image(np.zeros((80, 20, 3), dtype=np.uint8), (10, 20))
    assert tall.shape == (10, 20, 3)
    with pytest.raises(ValueError, match="uint8 RGB"):
        preprocess_image(np.zeros((8, 8), dtype=np.uint8), (4, 4))


def test_short_episodes_error_names_file_and_episode_or_are_skipped():
    from tests.conftest import FIXTURES
    path = FIXTURES / "rlds/bridge/0.1.0"
    with pytest.raises(DataError, match=r"bridge-train.tfrecord-00000-of-00001.*episode train/00000: 12 steps, "
                                        r"shorter than the 21"):
        DatasetIndex(get_spec("bridge"), path, min_length=21, use_cache=False)
    index = DatasetIndex(get_spec("bridge"), path, min_length=21, short_episodes="skip", use_cache=False)
    assert [e.length for e in index.entries["train"]] == [23]  # the 12- and 18-step episodes went
    assert len(index.skipped) == 2 and "train/00001: 18 steps" in index.skipped[1]


def test_spec_view_missing_from_data_is_an_error(tmp_path):
    from tests.conftest import FIXTURES
    spec = get_spec("bridge").to_json()
    spec["cameras"].append({"key": "observation/wrist_cam", "role": "wrist", "available_if": None})
    from xembody.data.registry.spec import DatasetSpec
    bad = from_dict(DatasetSpec, spec)
    with pytest.raises(DataError, match="names camera 'observation/wrist_cam', which is not in the data"):
        DatasetIndex(bad, FIXTURES / "rlds/bridge/0.1.0", use_cache=False)


def test_navigation_goal_range_applies_to_navigation_datasets_only(bridge):
    from tests.conftest import FIXTURES

    gnm = DatasetIndex(get_spec("go_stanford"), FIXTURES / "gnm/go_stanford", use_cache=False)
    cfg = SamplingConfig(context=1, chunk_size=4, goal_min=20, goal_max=40,
                         navigation_goal_range=(1, 3), image_size=(16, 16), short_episodes="keep")
    assert cfg.min_episode_length(navigation=True) == 2 and cfg.min_episode_length() == 21
    nav_entry, arm_entry = gnm.entries["train"][0], bridge.entries["train"][0]
    nav = [int(draw_sample(gnm, nav_entry, 0, np.random.default_rng(i), cfg)["distance"])
           for i in range(60)]
    assert set(nav) == {1, 2, 3}  # every offset of the navigation range, nothing else
    arm = draw_sample(bridge, arm_entry, 0, np.random.default_rng(0), cfg)
    assert arm["distance"] == arm_entry.length - 1  # 20-40 steps, clamped to a 12-step episode
    assert SamplingConfig().goal_range(navigation=True) == (20, 40)  # default: the paper's range


def test_navigation_goal_range_may_start_at_zero_the_current_frame(bridge):
    from tests.conftest import FIXTURES

    gnm = DatasetIndex(get_spec("go_stanford"), FIXTURES / "gnm/go_stanford", use_cache=False)
    cfg = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 0),
                         image_size=(16, 16), short_episodes="keep")
    entry = gnm.entries["train"][0]
    sample = draw_sample(gnm, entry, 3, np.random.default_rng(0), cfg)
    assert sample["distance"] == 0 and sample["goal_index"] == 3
    np.testing.assert_array_equal(sample["goal"], sample["obs"][-1])  # the goal IS the current frame
    assert not sample["action_pad"].all()  # its actions are still trained
    assert cfg.min_episode_length(navigation=True) == 2


def test_far_goals_are_frames_beyond_the_range_labelled_its_maximum(bridge):
    from tests.conftest import FIXTURES

    gnm = DatasetIndex(get_spec("go_stanford"), FIXTURES / "gnm/go_stanford", use_cache=False)
    cfg = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 3),
                         navigation_far_goal_prob=0.5, image_size=(16, 16), short_episodes="keep")
    entry = gnm.entries["train"][0]  # 24 frames
    episode = gnm.episode(entry)
    t = 10
    samples = [draw_sample(gnm, entry, t, np.random.default_rng(i), cfg) for i in range(200)]
    far = [s for s in samples if abs(int(s["goal_index"]) - t) > 3]
    near = [s for s in samples if abs(int(s["goal_index"]) - t) <= 3]
    assert 70 <= len(far) <= 130  # about half
    sides = {int(np.sign(int(s["goal_index"]) - t)) for s in far}
    assert sides == {-1, 1}  # frames before and after t
    offsets = {int(s["goal_index"]) - t for s in far}
    assert min(offsets) == -10 and max(offsets) == 13  # every far frame of the episode: 0..6, 14..23
    assert offsets.isdisjoint(range(-3, 4))
    for s in far:
        assert s["distance"] == 3  # the range's maximum: "at least this far"
        assert not s["goal_mask"]  # shown, or the label teaches nothing
        assert s["action_pad"].all()  # the actions do not lead to that goal
    frame = preprocess_image(episode.camera(entry.cameras[0]).decode_many([int(far[0]["goal_index"])])[0],
                             (16, 16))
    np.testing.assert_array_equal(far[0]["goal"], frame)
    for s in near:
        assert s["distance"] == s["goal_index"] - t and 0 <= s["distance"] <= 3
        assert not s["action_pad"].all()

    # an episode with no frame more than 3 steps from t gets ordinary goals
    short = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 12),
                           navigation_far_goal_prob=0.9, image_size=(16, 16), short_episodes="keep")
    small = gnm.entries["train"][1]  # 13 frames: none more than 12 steps from t = 6
    for i in range(20):
        s = draw_sample(gnm, small, 6, np.random.default_rng(i), short)
        assert s["distance"] == s["goal_index"] - 6 >= 0

    # arms never get far goals
    arm_entry = bridge.entries["train"][0]
    arm_cfg = SamplingConfig(context=1, chunk_size=4, goal_min=1, goal_max=2,
                             navigation_far_goal_prob=0.9, image_size=(16, 16), short_episodes="keep")
    for i in range(20):
        s = draw_sample(bridge, arm_entry, 3, np.random.default_rng(i), arm_cfg)
        assert s["distance"] in (1, 2) and s["goal_index"] == 3 + s["distance"]


def test_bad_sampling_config_names_the_field():
    with pytest.raises(ConfigError, match="goal_min"):
        from_dict(SamplingConfig, {"goal_min": 10, "goal_max": 5})
    with pytest.raises(ConfigError, match="navigation_goal_range: need 0 <= min <= max"):
        from_dict(SamplingConfig, {"navigation_goal_range": [5, 2]})
    with pytest.raises(ConfigError, match="navigation_far_goal_prob: must be in"):
        from_dict(SamplingConfig, {"navigation_far_goal_prob": 1.0})
    with pytest.raises(ConfigError, match="views: expected one of"):
        from_dict(SamplingConfig, {"views": "left_eye"})


def test_distance_pairs_are_frames_of_the_episode_labelled_with_their_offset(bridge):
    from tests.conftest import FIXTURES

    gnm = DatasetIndex(get_spec("go_stanford"), FIXTURES / "gnm/go_stanford", use_cache=False)
    base = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 5),
                          image_size=(16, 16), short_episodes="keep")
    paired = from_dict(SamplingConfig, {**base.__dict__, "distance_pairs": 3})
    entry = gnm.entries["train"][0]  # 24 frames
    frames = gnm.episode(entry).camera(entry.cameras[0])
    seen = Counter()
    for t in (0, 10, 21):
        for i in range(30):
            plain = draw_sample(gnm, entry, t, np.random.default_rng(i), base)
            s = draw_sample(gnm, entry, t, np.random.default_rng(i), paired)
            # drawn last: the sample itself is the one without pairs
            assert "pair_goals" not in plain and set(s) == set(plain) | {"pair_goals", "pair_distance"}
            for key in plain:
                np.testing.assert_array_equal(s[key], plain[key])
            assert s["pair_goals"].shape == (3, 16, 16, 3) and s["pair_goals"].dtype == np.uint8
            assert s["pair_distance"].dtype == np.float32
            for goal, d in zip(s["pair_goals"], s["pair_distance"]):
                assert 0 <= d <= 5 and t + d <= 23  # clamped to the last frame
                index = int(t + d)
                want = preprocess_image(frames.decode_many([index])[0], (16, 16))
                np.testing.assert_array_equal(goal, want)
                seen[int(d)] += 1
    assert set(seen) == set(range(6))  # every offset of the range is drawn
    # an arm dataset draws its pairs from its own goal range
    arm = from_dict(SamplingConfig, {**CFG.__dict__, "distance_pairs": 2})
    s = draw_sample(bridge, bridge.entries["train"][0], 2, np.random.default_rng(0), arm)
    assert all(4 <= d <= 8 for d in s["pair_distance"])
    with pytest.raises(ConfigError, match="distance_pairs: must be >= 0"):
        from_dict(SamplingConfig, {"distance_pairs": -1})
