"""Place goals: a frame of another run through the same place, with this run's label and actions."""

import json

import numpy as np
import pytest

from xembody.config import ConfigError, from_dict
from xembody.data.episode import DataError
from xembody.data.formats.gnm import write_gnm_trajectory
from xembody.data.index import DatasetIndex
from xembody.data.places import PlaceTable, read_places, write_places
from xembody.data.registry import get_spec
from xembody.data.sampling import SamplingConfig, draw_sample
from xembody.data.transforms import preprocess_image

T = 30
STEP_M = 0.1  # every run drives 0.1 m per step along x


def _run(dataset, name, *, y, yaw=0.0, shade):
    """A straight run along +x (or -x for yaw pi) at lateral offset ``y``; every frame is a
    flat grey of its own (run ``shade`` + step), so a goal image names its run and step."""
    x = np.arange(T) * STEP_M * (1 if yaw == 0.0 else -1) + (0 if yaw == 0.0 else (T - 1) * STEP_M)
    images = np.stack([np.full((16, 16, 3), shade + t, np.uint8) for t in range(T)])
    write_gnm_trajectory(dataset / name, np.column_stack([x, np.full(T, y)]), np.full(T, yaw), images,
                         {"drift": np.zeros(T, dtype=bool)})  # as the simulator writes it


def write_place_runs(dataset):
    """Five straight runs (module helpers' layout); a and b pass the same places."""
    _run(dataset, "a", y=0.0, shade=0)          # the run the samples are cut from
    _run(dataset, "b", y=0.05, shade=50)        # same layout, 5 cm aside: matches
    _run(dataset, "c", y=0.5, shade=100)        # same layout, 0.5 m aside: too far
    _run(dataset, "d", y=0.0, yaw=np.pi, shade=150)  # same places, facing the other way
    _run(dataset, "e", y=0.0, shade=190)        # the same poses in another layout
    write_places(dataset, {"a": 0, "b": 0, "c": 0, "d": 0, "e": 1})
    return dataset


@pytest.fixture
def runs(tmp_path):
    return write_place_runs(tmp_path / "sim_locobot_indoor")


def _index(path):
    return DatasetIndex(get_spec("sim_locobot"), path, use_cache=False, val_fraction=0.0)


def _frame(index, entry, step):
    decoded = index.episode(entry).camera(entry.cameras[0]).decode_many([step])[0]
    return preprocess_image(decoded, (16, 16))


def test_place_goals_come_from_another_run_at_the_place_with_this_runs_label(runs):
    index = _index(runs)
    entries = {e.ref.episode_id: e for e in index.entries["train"]}
    a, b = entries["a"], entries["b"]
    cfg = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 5),
                         navigation_place_goal_prob=1.0, navigation_place_radius=(0.08, 0.3),
                         image_size=(16, 16), goal_mask_prob=0.0, short_episodes="keep")
    t = 10
    for i in range(30):
        s = draw_sample(index, a, t, np.random.default_rng(i), cfg)
        g = int(s["distance"])
        assert 0 <= g <= 5
        # b's frame at a's place of t+g: b drives the same x, so it is b's step t+g
        assert s["goal_index"] == t + g
        np.testing.assert_array_equal(s["goal"], _frame(index, b, t + g))
        assert not np.array_equal(s["goal"], _frame(index, a, t + g))
        raw, pad = a.actions.chunk(t, 4)  # a's own actions, trained as usual
        np.testing.assert_allclose(s["actions"], index.stats.normalize(raw))
        np.testing.assert_array_equal(s["action_pad"], pad)

    # a 0.6 m radius reaches c too (0.5 m aside) but never d (facing away) nor e (other layout)
    table = PlaceTable(index.entries["train"], read_places(runs), 0.6, 0.3)
    owners = {index.entries["train"][i].ref.episode_id for i, _ in table.candidates(a, t)}
    assert owners == {"b", "c"}
    # of each run's frames within 0.6 m (steps t-5 .. t+5), the one level with a's pose
    assert sorted(int(s) for _, s in table.candidates(a, t)) == [t, t]


def test_place_goals_can_teach_the_distance_only(runs):
    index = _index(runs)
    a = next(e for e in index.entries["train"] if e.ref.episode_id == "a")
    cfg = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 5),
                         navigation_place_goal_prob=1.0, navigation_place_radius=(0.08, 0.3),
                         navigation_place_goal_actions=False,
                         image_size=(16, 16), goal_mask_prob=0.0, short_episodes="keep")
    labelled = SamplingConfig(**{**cfg.__dict__, "navigation_place_goal_actions": True})
    for i in range(10):
        s = draw_sample(index, a, 10, np.random.default_rng(i), cfg)
        with_actions = draw_sample(index, a, 10, np.random.default_rng(i), labelled)
        assert s["place_goal"] and s["distance"] == with_actions["distance"]
        np.testing.assert_array_equal(s["goal"], with_actions["goal"])  # the same draw
        assert s["action_pad"].all() and not with_actions["action_pad"].any()
        np.testing.assert_array_equal(s["actions"], index.stats.normalize(np.zeros((4, 7))))
    # the run's own goals keep their actions
    own = SamplingConfig(**{**cfg.__dict__, "navigation_place_radius": (0.01, 0.3)})
    s = draw_sample(index, a, 10, np.random.default_rng(0), own)
    assert not s["place_goal"] and not s["action_pad"].any()


def test_without_places_or_a_match_the_goal_is_this_runs_own_frame(runs):
    index = _index(runs)
    a = next(e for e in index.entries["train"] if e.ref.episode_id == "a")
    base = SamplingConfig(context=1, chunk_size=4, navigation_goal_range=(0, 5),
                          image_size=(16, 16), short_episodes="keep")
    place = SamplingConfig(**{**base.__dict__, "navigation_place_goal_prob": 1.0})
    for i in range(10):
        plain = draw_sample(index, a, 10, np.random.default_rng(i), base)
        assert np.array_equal(plain["goal"], _frame(index, a, int(plain["goal_index"])))
    # within 1 cm no other run passed: the goal stays a's own frame, drawn as without places
    tight = SamplingConfig(**{**place.__dict__, "navigation_place_radius": (0.01, 0.3)})
    for i in range(10):
        s = draw_sample(index, a, 10, np.random.default_rng(i), tight)
        np.testing.assert_array_equal(s["goal"], _frame(index, a, int(s["goal_index"])))

    # a hidden goal is never another run's: nothing is read for a frame the model never sees
    hidden = SamplingConfig(**{**place.__dict__, "goal_mask_prob": 1.0})
    for i in range(10):
        s = draw_sample(index, a, 10, np.random.default_rng(i), hidden)
        assert s["goal_mask"] and not s["place_goal"]
        np.testing.assert_array_equal(s["goal"], _frame(index, a, int(s["goal_index"])))

    (runs / "places.json").unlink()
    index = _index(runs)
    a = next(e for e in index.entries["train"] if e.ref.episode_id == "a")
    assert index.place_table(0.2, 0.3) is None
    for i in range(10):
        s = draw_sample(index, a, 10, np.random.default_rng(i), place)
        np.testing.assert_array_equal(s["goal"], _frame(index, a, int(s["goal_index"])))


def test_bad_places_file_names_the_file_and_the_key(runs):
    path = runs / "places.json"
    path.write_text("{not json")
    with pytest.raises(DataError, match="places.json: not readable JSON"):
        read_places(runs)
    path.write_text(json.dumps({"format": "xembody-places", "version": 2, "groups": {}}))
    with pytest.raises(DataError, match="'version' 2 is not the supported 1"):
        read_places(runs)
    path.write_text(json.dumps({"format": "xembody-places", "version": 1, "groups": ["a"]}))
    with pytest.raises(DataError, match="'groups' must map episode ids to group names"):
        read_places(runs)
    with pytest.raises(ConfigError, match="navigation_place_goal_prob: must be in"):
        from_dict(SamplingConfig, {"navigation_place_goal_prob": 1.5})
    with pytest.raises(ConfigError, match="navigation_place_radius: need"):
        from_dict(SamplingConfig, {"navigation_place_radius": [0.2, 0.0]})
