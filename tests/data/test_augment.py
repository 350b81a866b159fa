"""Training augmentation: known shifts and colour changes, history vs goal drawn apart, train only."""

import dataclasses

import numpy as np
import pytest
from tests.data.test_mixture import SAMPLING, SMALL, config

from xembody.config import ConfigError, from_dict
from xembody.data.augment import AugmentConfig, augment_group, augment_sample
from xembody.data.mixture import Mixture
from xembody.data.sampling import SamplingConfig


class FixedDraws:
    """A stand-in generator that returns the given shift and colour draws."""

    def __init__(self, shift, factors):
        self.shift, self.factors = np.array(shift), np.array(factors, dtype=float)

    def integers(self, lo, hi, size):
        assert size == 2 and np.all((lo <= self.shift) & (self.shift < hi))
        return self.shift

    def uniform(self, lo, hi, size):
        return self.factors


def test_shift_moves_content_and_repeats_the_edge():
    frames = np.zeros((2, 8, 8, 3), dtype=np.uint8)
    frames[:, 3, 4] = 200
    frames[:, :, 0] = 50  # left column, repeated into the gap of a right shift
    out = augment_group(frames, AugmentConfig(), FixedDraws([2, 3], [0, 0, 0]), shift_px=3)
    assert out.shape == frames.shape and out.dtype == np.uint8
    assert np.all(out[:, 5, 7] == 200) and np.count_nonzero(out == 200) == 2 * 3
    assert np.all(out[:, :, :4] == 50)  # 3 new columns + the original left column


def test_colour_factors_have_their_known_effect():
    grey = np.full((1, 4, 4, 3), 100, dtype=np.uint8)
    bright = AugmentConfig(domains="all", brightness=0.5)
    assert np.all(augment_group(grey, bright, FixedDraws([0, 0], [0.4, 0, 0])) == 120)
    contrast = AugmentConfig(domains="all", contrast=0.5)  # a flat image has no contrast to change
    assert np.all(augment_group(grey, contrast, FixedDraws([0, 0], [0, 0.5, 0])) == 100)
    colour = np.zeros((1, 4, 4, 3), dtype=np.uint8)
    colour[..., 0] = 200
    desaturated = augment_group(colour, AugmentConfig(domains="all", saturation=0.9),
                                FixedDraws([0, 0], [0, 0, -1.0]))  # factor 1 - 0.9
    grey_level = 0.299 * 200
    expected = np.rint(grey_level + 0.1 * (np.array([200, 0, 0]) - grey_level))  # [74, 54, 54]
    assert np.array_equal(desaturated[0, 0, 0], expected)


def test_history_frames_share_one_draw_and_only_the_goal_moves():
    frame = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    sample = {"obs": np.stack([frame, frame, frame]), "goal": frame.copy()}
    shift_only = AugmentConfig(domains="all", goal_shift_px=4)
    colour = AugmentConfig(domains="all", goal_shift_px=4, brightness=0.3, contrast=0.3,
                           saturation=0.3)
    moved = differs = 0
    for seed in range(8):
        out = augment_sample(sample, shift_only, np.random.default_rng(seed))
        assert np.array_equal(out["obs"], sample["obs"])
        moved += not np.array_equal(out["goal"], frame)
        out = augment_sample(sample, colour, np.random.default_rng(seed))
        assert all(np.array_equal(out["obs"][0], f) for f in out["obs"][1:])
        differs += not np.array_equal(out["obs"][-1], out["goal"])
    assert moved >= 6 and differs == 8
    assert np.array_equal(sample["goal"], frame)  # the input sample is left alone


def test_a_distance_only_shift_moves_only_goals_without_action_labels():
    frame = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    labelled = {"obs": frame[None], "goal": frame.copy(), "action_pad": np.zeros(4, bool)}
    distance_only = {**labelled, "action_pad": np.ones(4, bool)}
    scoped = AugmentConfig(domains="all", goal_shift_px=4, goal_shift_scope="distance_only")
    everywhere = AugmentConfig(domains="all", goal_shift_px=4)
    moved = {"labelled": 0, "distance_only": 0, "all": 0}
    for seed in range(8):
        moved["labelled"] += not np.array_equal(
            augment_sample(labelled, scoped, np.random.default_rng(seed))["goal"], frame)
        moved["distance_only"] += not np.array_equal(
            augment_sample(distance_only, scoped, np.random.default_rng(seed))["goal"], frame)
        moved["all"] += not np.array_equal(
            augment_sample(labelled, everywhere, np.random.default_rng(seed))["goal"], frame)
    assert moved["labelled"] == 0 and moved["distance_only"] >= 6 and moved["all"] >= 6
    # the same number of draws either way: the next draw of the generator is the same
    rngs = [np.random.default_rng(3), np.random.default_rng(3)]
    augment_sample(labelled, scoped, rngs[0])
    augment_sample(labelled, everywhere, rngs[1])
    assert rngs[0].random() == rngs[1].random()


def test_only_training_samples_of_the_chosen_domains_are_augmented():
    sampling = dataclasses.replace(SAMPLING, augment=AugmentConfig(
        domains="navigation", goal_shift_px=2, brightness=0.3))
    plain = Mixture(config(SMALL, balance={"manipulation": 0.5, "navigation": 0.5}), SAMPLING)
    augmented = Mixture(config(SMALL, balance={"manipulation": 0.5, "navigation": 0.5}), sampling)
    changed = {"navigation": 0, "manipulation": 0}
    for i in range(40):
        a, b = plain.sample(i, seed=7), augmented.sample(i, seed=7)
        assert a["t"] == b["t"] and a["goal_index"] == b["goal_index"]  # same draw before augmenting
        domain = "navigation" if plain.indexes[int(a["dataset_id"])].spec.is_navigation else "manipulation"
        changed[domain] += not (np.array_equal(a["obs"], b["obs"]) and np.array_equal(a["goal"], b["goal"]))
        again = augmented.sample(i, seed=7)
        assert np.array_equal(again["obs"], b["obs"]) and np.array_equal(again["goal"], b["goal"])
        va, vb = plain.sample(i, seed=7, split="val"), augmented.sample(i, seed=7, split="val")
        assert np.array_equal(va["obs"], vb["obs"]) and np.array_equal(va["goal"], vb["goal"])
    assert changed["manipulation"] == 0 and changed["navigation"] > 5


@pytest.mark.parametrize("field, value", [("goal_shift_px", -1), ("brightness", 1.0),
                                          ("saturation", -0.1), ("domains", "arms"),
                                          ("goal_shift_scope", "actions")])
def test_bad_augment_settings_name_the_field(field, value):
    literal = field in ("domains", "goal_shift_scope")
    with pytest.raises(ConfigError, match=field if not literal else "augment"):
        from_dict(SamplingConfig, {"augment": {field: value}}, "sampling")


def _reference_colour(frames, brightness, contrast, saturation):
    """The colour change step by step, as torchvision's adjust_* order describes it."""
    luma = np.array([0.299, 0.587, 0.114])
    x = frames.astype(np.float64) * brightness
    mean = (x @ luma).mean(axis=(1, 2), keepdims=True)[..., None]
    x = (x - mean) * contrast + mean
    grey = (x @ luma)[..., None]
    x = (x - grey) * saturation + grey
    return np.clip(np.rint(x), 0, 255)


def test_fused_colour_and_gather_shift_match_the_step_by_step_reference():
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, (3, 16, 16, 3), dtype=np.uint8)
    config = AugmentConfig(domains="all", brightness=0.4, contrast=0.4, saturation=0.4)
    for factors in ([0.9, -0.8, 0.7], [-1.0, 1.0, -1.0], [0.3, 0.2, -0.5]):
        out = augment_group(frames, config, FixedDraws([0, 0], factors))
        expected = _reference_colour(frames, *(1 + 0.4 * np.array(factors)))
        # one affine map in float32 against three steps in float64: at most one grey level
        assert np.abs(out.astype(int) - expected).max() <= 1
        assert np.mean(out != expected) < 0.01
    for dy, dx in ([2, -3], [-4, 4], [0, 1]):
        out = augment_group(frames, AugmentConfig(), FixedDraws([dy, dx], [0, 0, 0]), shift_px=4)
        padded = np.pad(frames, ((0, 0), (4, 4), (4, 4), (0, 0)), mode="edge")
        assert np.array_equal(out, padded[:, 4 - dy:4 - dy + 16, 4 - dx:4 - dx + 16])
