"""`xembody demo --quick`: every stage of the main job at toy size (slow: several minutes)."""

import json

import pytest

from xembody.demo import QUICK, _check_recording, run_demo
from xembody.sim.navigation.record import RECORDING_FORMAT


@pytest.mark.slow
def test_quick_demo_runs_every_stage(tmp_path):
    summary = run_demo(tmp_path, quick=True)
    names = {row["dataset"]: row for row in summary["data"]}
    assert set(names) == {"sim_widowx_two_object_reach", "sim_locobot_indoor"}
    assert (tmp_path / "data/sim_widowx_two_object_reach/1.0.0/features.json").exists()  # RLDS
    assert (tmp_path / "data/data_splits/sim_locobot_indoor/train/traj_names.txt").exists()  # GNM
    assert summary["checkpoint"].endswith("step_0000030")
    agents = [r["agent"] for r in summary["results"]]
    assert agents == ["cpu-small (this run)", "expert", "random"]
    expert = summary["results"][1]["tasks"]
    assert expert["widowx/two_object_reach"]["success_rate"] == 1.0
    assert expert["locobot/eval_hallway"]["success_rate"] == 1.0
    report = (tmp_path / "report.md").read_text()
    assert "## Closed-loop evaluation" in report and "| expert |" in report
    assert "route 100%" in report  # the expert drives the whole hallway route
    assert (tmp_path / "eval/traces/policy/locobot_eval_hallway_seed100000.jsonl").exists()
    assert json.loads((tmp_path / "results.json").read_text())["plan"]["train_steps"] == 30
    assert (tmp_path / "eval/manipulation.png").exists() and (tmp_path / "eval/navigation.png").exists()
    info = json.loads((tmp_path / "data/sim_locobot_indoor/sim_info.json").read_text())
    assert info["excursion_rate"] == QUICK.nav_excursion_rate > 0  # recovery data


def test_a_navigation_dataset_recorded_another_way_is_refused(tmp_path):
    info = {"excursion_rate": 0.0, "recording_format": RECORDING_FORMAT}
    (tmp_path / "sim_info.json").write_text(json.dumps(info))
    _check_recording(tmp_path, 0.0)
    with pytest.raises(ValueError, match=r"sim_info.json: 'excursion_rate' is 0.0, this demo "
                                         r"records 0.2; delete"):
        _check_recording(tmp_path, 0.2)
    (tmp_path / "sim_info.json").write_text(json.dumps({}))  # recorded before excursions
    with pytest.raises(ValueError, match="'excursion_rate' is 0.0"):
        _check_recording(tmp_path, 0.2)
    # recorded before the drift flags: the same rate, an older format
    (tmp_path / "sim_info.json").write_text(json.dumps({"excursion_rate": 0.2}))
    with pytest.raises(ValueError, match=f"'recording_format' is 1, this demo records "
                                         f"{RECORDING_FORMAT}; delete"):
        _check_recording(tmp_path, 0.2)
