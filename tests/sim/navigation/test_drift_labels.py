"""Drift labels: the expert's excursions are flagged per step, and the sampler learns the
steering back from them, not the drift itself (DART's rule)."""

from __future__ import annotations

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.data.alignment import AlignedActions, navigation_drift
from xembody.data.episode import DataError, Episode
from xembody.data.formats.gnm import GnmReader
from xembody.data.index import DatasetIndex
from xembody.data.registry import get_spec
from xembody.data.sampling import SamplingConfig, draw_sample


def _straight(drift_steps, length=12):
    """A run along +x, 0.1 m per step, drifting at ``drift_steps``."""
    drift = np.zeros(length, dtype=bool)
    drift[list(drift_steps)] = True
    positions = np.column_stack([0.1 * np.arange(length), np.zeros(length)])
    return AlignedActions(length, positions=positions, yaw=np.zeros(length), spacing=0.1,
                          drift=drift)


def test_a_chunk_is_padded_from_its_first_drift_step_on():
    actions = _straight([5, 6])
    out, pad = actions.chunk(3, 4)  # steps 3, 4 are the expert's, 5 and 6 the drift
    np.testing.assert_array_equal(pad, [False, False, True, True])
    np.testing.assert_allclose(out[:2, 2], -1.0)  # one spacing forward ("down" is -z)
    assert not out[2:].any()  # padded steps are zero motion, as past the episode's end
    assert actions.chunk(5, 4)[1].all()  # a drift step's own chunk teaches nothing
    assert not actions.chunk(7, 4)[1].any()  # the frames the drift left: the expert's labels
    out, pad = actions.chunk(3, 4, imitate_drift=True)
    assert not pad.any()
    np.testing.assert_allclose(out[:, 2], -1.0)
    # past the end and a drift together: the first of the two
    np.testing.assert_array_equal(_straight([10]).chunk(8, 4)[1], [False, False, True, True])
    # statistics count only what the sampler learns by default
    # (chunks at t = 0..10 hold 4, 4, 3, 2, 1, 0, 0, 4, 3, 2, 1 labelled steps; 38 without drift)
    assert len(actions.all_chunk_actions(4)) == 24
    assert len(_straight([]).all_chunk_actions(4)) == 38


def test_drift_flags_must_be_booleans_of_the_named_field():
    nav = get_spec("sim_locobot").navigation
    steps = {"position": np.zeros((3, 2)), "yaw": np.zeros(3)}
    with pytest.raises(DataError, match="key .drift.: missing step field, which the spec names as navigation.drift_key"):
        navigation_drift(Episode("e", "train", 3, dict(steps), source="f"), nav)
    bad = Episode("e", "train", 3, {**steps, "drift": np.array([0.0, 0.5, 1.0])}, source="f")
    with pytest.raises(DataError, match="f: episode e: key 'drift': expected drift flags"):
        navigation_drift(bad, nav)
    ok = Episode("e", "train", 3, {**steps, "drift": np.array([0, 1, 0])}, source="f")
    np.testing.assert_array_equal(navigation_drift(ok, nav), [False, True, False])


def test_recorded_drift_reaches_the_samples(tmp_path, capsys):
    out = tmp_path / "data"
    assert main(["sim", "record", "--embodiment", "locobot", "--task", "indoor", "--episodes",
                 "2", "--image-size", "16", "--excursions", "1.0", "--out", str(out)]) == 0
    capsys.readouterr()
    path = out / "sim_locobot_indoor"
    reader = GnmReader(path)
    refs = [r for refs in reader.splits().values() for r in refs]
    flags = [reader.read(r).steps["drift"] for r in refs]
    for ref, drift in zip(refs, flags):
        assert drift.dtype == bool and drift.shape == (ref.length,)
        assert not drift[-1]  # no step leaves the last frame
    assert any(d.any() for d in flags)  # one excursion a second: both runs drift
    for use_cache in (False, True, True):  # built, saved, then read from the cache
        index = DatasetIndex(get_spec("sim_locobot"), path, chunk_size=8, val_fraction=0.0,
                             use_cache=use_cache)
        entries = index.entries["train"]
        by_id = {e.ref.episode_id: e for e in entries}
        for ref, drift in zip(refs, flags):
            np.testing.assert_array_equal(by_id[ref.episode_id].actions.drift, drift)
    entry = next(e for e in entries if e.actions.drift.any())
    t = int(np.flatnonzero(entry.actions.drift)[0])
    config = SamplingConfig(context=1, chunk_size=8, navigation_goal_range=(0, 4),
                            image_size=(16, 16))
    sample = draw_sample(index, entry, t, np.random.default_rng(0), config)
    assert sample["action_pad"].all()
    imitated = SamplingConfig(context=1, chunk_size=8, navigation_goal_range=(0, 4),
                              image_size=(16, 16), imitate_drift=True)
    sample = draw_sample(index, entry, t, np.random.default_rng(0), imitated)
    assert not sample["action_pad"][0]
    assert np.abs(sample["actions"][0, 1]) > 0  # the held turn moves the robot sideways
