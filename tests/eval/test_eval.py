"""The closed-loop harness: the expert reaches its own success, chance stays near zero."""

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.eval.agents import AgentSpec
from xembody.eval.mobile import localized_share, pose_to_node_distances, route_progress
from xembody.eval.report import markdown_table, write_report
from xembody.eval.run import evaluate
from xembody.eval.suites import EvalTask, select_tasks, suite_tasks
from xembody.sim.expert_eval import expert_success

os.environ.setdefault("MUJOCO_GL", "egl")
SEEDS = 100_000
TASKS = suite_tasks("manipulation")


def test_expert_agent_reproduces_the_experts_own_success(tmp_path):
    results = evaluate(TASKS, AgentSpec("expert"), 3, workers=2, seed_start=SEEDS, videos=1,
                       out=tmp_path, progress=False)
    for task in TASKS:
        own = expert_success(task.embodiment, task.task, 3, seed_start=SEEDS)
        cell = results["tasks"][task.key]
        assert cell["successes"] == own["successes"], task.key
        assert cell["success_rate"] >= 2 / 3
        assert len(cell["videos"]) == 1 and os.path.getsize(cell["videos"][0]) > 1000
    files = write_report([results], tmp_path, title="t")
    table = Path(files["table"]).read_text()
    assert "| expert |" in table and "widowx/shelf" in table
    assert json.loads(Path(files["results"]).read_text())["results"][0]["agent"] == "expert"
    assert (tmp_path / "manipulation.png").stat().st_size > 5000


def test_the_tables_legend_names_only_what_its_cells_show():
    def cell(suite, **extra):
        return {"suite": suite, "success_rate": 0.5, "ci95": (0.2, 0.8), "episodes": 10,
                "collisions_per_episode": 0.0, **extra}

    manipulation = markdown_table([{"agent": "a", "tasks": {"widowx/shelf": cell("manipulation")}}])
    assert "| a | 50% [20-80] | 50% |" in manipulation
    assert "10 seeded episodes" in manipulation
    assert "coll." not in manipulation and "route" not in manipulation and "loc." not in manipulation
    navigation = markdown_table([{"agent": "b", "tasks": {"locobot/eval_hallway": cell(
        "navigation", route_progress=0.9, localized_share=0.25)}}])
    assert "50% [20-80], coll. 0.00, route 90%, loc. 25%" in navigation
    assert "coll. = collision events" in navigation and "route = mean share" in navigation
    assert "loc. = share of the navigator's steps" in navigation


def test_random_agent_stays_near_zero():
    results = evaluate(TASKS, AgentSpec("random"), 4, workers=2, seed_start=SEEDS, progress=False)
    # every setting of the agent, so the row can be run again
    assert results["agent_spec"] == dataclasses.asdict(AgentSpec("random"))
    assert results["agent_spec"]["node_spacing_s"] == 1.0
    assert results["agent_spec"]["waypoint_spacing"] is None
    assert sum(c["successes"] for c in results["tasks"].values()) == 0


def test_policy_agent_runs_a_checkpoint_in_closed_loop(tmp_path):
    from xembody.testing import write_untrained_checkpoint

    ckpt = write_untrained_checkpoint(tmp_path / "ckpt", datasets=("sim_widowx", "go_stanford"))
    task = (EvalTask("manipulation", "two_object_reach", "widowx"),)
    results = evaluate(task, AgentSpec("policy", checkpoint=str(ckpt)), 1, image_size=32,
                       seed_start=SEEDS, progress=False)
    cell = results["tasks"]["widowx/two_object_reach"]
    assert cell["episodes"] == 1 and cell["steps_per_episode"] > 1
    with pytest.raises(ValueError, match="none of which is sim_franka"):
        evaluate((EvalTask("manipulation", "two_object_reach", "franka"),),
                 AgentSpec("policy", checkpoint=str(ckpt)), 1, image_size=32, progress=False)


def test_unknown_suite_is_named():
    with pytest.raises(ValueError, match="unknown suite 'kitchen'"):
        suite_tasks("kitchen")


def test_task_filter_keeps_the_named_tasks_and_names_a_wrong_one(capsys):
    nav = suite_tasks("navigation")
    picked = select_tasks(nav, ["tello/eval_kitchen", "locobot/eval_hallway"])
    assert [t.key for t in picked] == ["tello/eval_kitchen", "locobot/eval_hallway"]
    assert select_tasks(nav, None) == nav
    code = main(["eval", "--agent", "random", "--suite", "navigation", "--task", "locobot/hallway"])
    err = capsys.readouterr().err
    assert code == 1 and "'locobot/hallway'" in err and "locobot/eval_hallway" in err
    code = main(["eval", "--agent", "random", "--suite", "navigation", "--node-spacing", "-1"])
    assert code == 1 and "--node-spacing: must be >= 0 seconds" in capsys.readouterr().err
    code = main(["eval", "--agent", "random", "--suite", "navigation", "--lost-distance", "0"])
    assert code == 1 and "--lost-distance: must be > 0 steps" in capsys.readouterr().err
    code = main(["eval", "--agent", "random", "--suite", "navigation", "--search-ahead", "0"])
    assert code == 1 and "--search-ahead: must be >= 1 node" in capsys.readouterr().err
    code = main(["eval", "--agent", "random", "--suite", "navigation", "--view-shift-max", "-4"])
    assert code == 1 and "--view-shift-max: must be >= 0 pixels" in capsys.readouterr().err


def test_navigation_and_egg_suites_through_the_deploy_runtime(tmp_path):
    """Expert (oracle distances/waypoints on the true pose) reaches every goal by the map;
    chance never does. Maps are recorded once and reused."""
    nav = (EvalTask("navigation", "eval_hallway", "locobot"), EvalTask("navigation", "eval_kitchen", "tello"))
    egg = suite_tasks("mobile_manipulation")
    expert = evaluate(nav + egg, AgentSpec("expert"), 2, workers=2, image_size=32, out=tmp_path,
                      videos=1, progress=False)
    for key in ("locobot/eval_hallway", "tello/eval_kitchen", "mobile_aloha/egg_navigate",
                "mobile_aloha/egg_pick", "mobile_aloha/egg_place"):
        cell = expert["tasks"][key]
        assert cell["success_rate"] == 1.0 and cell["collisions_per_episode"] == 0, key
    assert all(expert["tasks"][t.key]["route_progress"] == 1.0 for t in nav)
    assert all(expert["tasks"][t.key]["localized_share"] == 1.0 for t in nav)
    trace = [json.loads(line) for line in
             (tmp_path / "traces/expert/locobot_eval_hallway_seed100000.jsonl").read_text().splitlines()]
    nodes = len(json.loads((tmp_path / "maps/locobot_eval_hallway_32px/map.json").read_text())["nodes"])
    assert trace[0]["true_node"] <= 3 and trace[-1]["true_node"] >= nodes - 12  # start to goal radius
    assert all(abs(row["node"] - row["true_node"]) <= 3 for row in trace)  # the oracle localizes
    assert all(len(row["candidates"]) == len(row["distances"]) for row in trace)
    assert not any(row["searched"] for row in trace)  # the lost search is off by default
    # the default follows one node per second of the 4 Hz map: every 4th and the final one
    followed = {row["subgoal"] for row in trace} | {c for row in trace for c in row["candidates"]}
    assert followed <= set(range(0, nodes, 4)) | {nodes - 1} and nodes - 1 in followed
    assert len(list((tmp_path / "maps").iterdir())) == 3
    # the Tello flies the evaluation scenes with corner markers, as in the paper
    tello = json.loads((tmp_path / "maps/tello_eval_kitchen_corner_markers_32px/sim.json").read_text())
    assert tello["scene"] == "eval_kitchen+corner_markers"
    locobot = json.loads((tmp_path / "maps/locobot_eval_hallway_32px/sim.json").read_text())
    assert locobot["scene"] == "eval_hallway" and locobot["world_version"] >= 2
    assert (tmp_path / "videos/locobot_eval_hallway_seed100000.mp4").stat().st_size > 1000
    chance = evaluate(nav, AgentSpec("random"), 2, workers=2, image_size=32, out=tmp_path,
                      progress=False)
    assert all(c["successes"] == 0 for c in chance["tasks"].values())
    assert all(0.0 <= c["route_progress"] < 0.5 for c in chance["tasks"].values())
    table = write_report([expert, chance], tmp_path, title="nav")
    md = Path(table["table"]).read_text()
    assert "| expert |" in md and "| random |" in md and "egg_pick" in md and "route 100%" in md
    assert "loc. 100%" in md
    # the paper's navigation figure: one group per robot
    assert table["plots"]["navigation_by_robot"] == "navigation_by_robot.png"
    assert (tmp_path / "navigation_by_robot.png").stat().st_size > 5000


def test_navigation_video_shows_the_camera_the_subgoal_and_the_localized_node():
    from types import SimpleNamespace

    from xembody.eval.mobile import VIDEO_SCALE, navigation_video_frames

    images = [np.full((8, 8, 3), 10 * i, dtype=np.uint8) for i in range(6)]
    topomap = SimpleNamespace(images=images)
    camera = [np.full((8, 8, 3), 255, dtype=np.uint8)] * 3
    steps = [SimpleNamespace(node=0, subgoal=4), SimpleNamespace(node=2, subgoal=5)]
    frames = navigation_video_frames(camera, steps, topomap)
    assert len(frames) == 3  # the frame after the last step keeps the last decision
    side = 8 * VIDEO_SCALE
    assert frames[0].shape == (side + 14, 3 * side + 8, 3)
    subgoal = frames[1][14:, side + 4:2 * side + 4]
    localized = frames[1][14:, 2 * side + 8:]
    assert (subgoal == 50).all() and (localized == 20).all()
    assert (frames[2][14:, side + 4:2 * side + 4] == 50).all()
    assert (frames[0][14:, :side] == 255).all()


def test_navigation_suite_refuses_a_checkpoint_without_navigation_data(tmp_path, capsys):
    from xembody.testing import write_untrained_checkpoint

    ckpt = write_untrained_checkpoint(tmp_path / "ckpt", datasets=("sim_widowx",))
    code = main(["eval", "--checkpoint", str(ckpt), "--suite", "navigation", "--episodes", "1",
                 "--out", str(tmp_path / "ev")])
    err = capsys.readouterr().err
    assert code == 1 and "trained without navigation data" in err and "sim_widowx" in err
    assert not (tmp_path / "ev").exists()


def test_a_map_of_an_older_world_is_recorded_again(tmp_path):
    from xembody.eval.mobile import map_for

    folder = map_for("locobot", "calibration", 32, tmp_path)
    sidecar = folder / "sim.json"
    meta = json.loads(sidecar.read_text())
    sidecar.write_text(json.dumps({**meta, "world_version": 1}))
    stamp = (folder / "map.json").stat().st_mtime_ns
    assert map_for("locobot", "calibration", 32, tmp_path) == folder
    assert json.loads(sidecar.read_text())["world_version"] == meta["world_version"]
    assert (folder / "map.json").stat().st_mtime_ns != stamp
    stamp = (folder / "map.json").stat().st_mtime_ns
    map_for("locobot", "calibration", 32, tmp_path)  # current: reused
    assert (folder / "map.json").stat().st_mtime_ns == stamp


def test_route_progress_counts_the_furthest_node_passed_in_order():
    route = np.stack([np.linspace(0, 10, 11), np.zeros(11), np.zeros(11)], axis=1)  # 1 m apart
    poses = [[0.2, 0.1, 0.0],
             [3.0, 2.0, 0.0],   # 2 m beside the route: no node counts
             [6.1, 0.3, 1.0],   # cut straight to node 6
             [2.0, 0.0, 0.0]]   # and back: the furthest stays
    to_nodes = pose_to_node_distances(poses, route)
    assert to_nodes.shape == (4, 11) and to_nodes[1, 3] == pytest.approx(2.0)
    assert route_progress(to_nodes[:1], radius_m=0.5) == 0.0
    assert route_progress(to_nodes[:2], radius_m=0.5) == 0.0
    assert route_progress(to_nodes, radius_m=0.5) == pytest.approx(0.6)


def test_localized_share_counts_the_steps_near_the_robots_node():
    rows = [{"node": n, "true_node": t} for n, t in [(0, 1), (0, 8), (0, 9), (20, 100), (96, 100)]]
    assert localized_share(rows) == pytest.approx(3 / 5)  # 1, 8 and 4 nodes off; 9 and 80 not
    assert localized_share(rows, tolerance=0) == 0.0
    assert np.isnan(localized_share([]))
