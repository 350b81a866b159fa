"""Excursion labels: runs cut at the expert's drifts so every label is the expert's steering."""

from __future__ import annotations

import json

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.data.formats.gnm import GnmReader
from xembody.sim.navigation.record import NavRecordConfig, drift_free_segments


def test_segments_cut_at_every_drift_step_and_drop_short_pieces():
    # steps 5-7 drift (frames 5 -> 8), step 14 drifts, 20 frames in all
    drift = np.zeros(19, dtype=bool)
    drift[[5, 6, 7, 14]] = True
    # frame 5 is still the expert's (reached by step 4) and ends the first piece; frames 6-7
    # are inside the drift; frame 8 is where the drift left the robot; 14 ends a piece
    assert drift_free_segments(drift, min_frames=2) == [(0, 6), (8, 15), (15, 20)]
    assert drift_free_segments(drift, min_frames=6) == [(0, 6), (8, 15)]
    assert drift_free_segments(np.zeros(9, dtype=bool)) == [(0, 10)]
    assert drift_free_segments(np.ones(9, dtype=bool), min_frames=2) == []
    # no kept piece holds a drift step: for every piece, steps a .. b-2 are the expert's
    for a, b in drift_free_segments(drift, min_frames=1):
        assert not drift[a:b - 1].any()


def test_expert_labels_need_excursions_and_a_known_name():
    with pytest.raises(ValueError, match="excursion_labels: expected one of"):
        NavRecordConfig("locobot", "indoor", excursion_rate=0.2, excursion_labels="clean")
    with pytest.raises(ValueError, match="needs excursion_rate > 0"):
        NavRecordConfig("locobot", "indoor", excursion_labels="expert")


def test_cli_writes_the_runs_as_drift_free_pieces(tmp_path, capsys):
    args = ["sim", "record", "--embodiment", "locobot", "--task", "indoor", "--episodes", "2",
            "--image-size", "16", "--excursions", "1.0"]
    assert main([*args, "--out", str(tmp_path / "driven")]) == 0
    assert main([*args, "--out", str(tmp_path / "expert"), "--excursion-labels", "expert"]) == 0
    capsys.readouterr()
    driven, expert = (tmp_path / d / "sim_locobot_indoor" for d in ("driven", "expert"))
    info = json.loads((expert / "sim_info.json").read_text())
    assert info["excursion_labels"] == "expert"
    whole = {r.episode_id: r for refs in GnmReader(driven).splits().values() for r in refs}
    pieces = [r for refs in GnmReader(expert).splits().values() for r in refs]
    assert len(pieces) > len(whole)
    for row in info["episodes"]:
        run = GnmReader(driven).read(whole[row["trajectory"]]).steps["position"]
        kept = 0
        for name, a, b in row["pieces"]:
            ref = next(r for r in pieces if r.episode_id == name)
            piece = GnmReader(expert).read(ref).steps["position"]
            np.testing.assert_allclose(piece, run[a:b])  # the run's own frames, cut
            kept += b - a
        assert 0 < kept < len(run)  # the drifts' inner frames are gone
    places = json.loads((expert / "places.json").read_text())["groups"]
    assert set(places) == {r.episode_id for r in pieces}  # every piece keeps its layout's frame
    assert main(["sim", "record", "--embodiment", "widowx", "--task", "two_object_reach",
                 "--episodes", "1", "--out", str(tmp_path / "bad"), "--excursion-labels",
                 "expert"]) == 2
    assert "--excursion-labels" in capsys.readouterr().err
