"""``xembody sim`` for the mobile robots: record, record-map, list, expert, gallery."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from xembody.cli.main import main
from xembody.data.formats.gnm import GnmReader
from xembody.data.formats.topomap import TopologicalMap
from xembody.sim.gallery import write_gallery


def test_cli_records_gnm_data_and_refuses_what_must_not_be_training_data(tmp_path, capsys):
    assert main(["sim", "record", "--embodiment", "locobot", "--task", "trail", "--episodes",
                 "2", "--out", str(tmp_path), "--image-size", "24", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    path = tmp_path / "sim_locobot_trail"
    assert summary["path"] == str(path) and summary["episodes"] == 2
    refs = GnmReader(path).splits()["train"]
    assert sum(r.length for r in refs) == summary["steps"]
    assert GnmReader(path).read(refs[0]).images["image"][0].shape == (24, 24, 3)
    for bad, words in ((["--embodiment", "locobot", "--task", "road"], "records in"),
                       (["--embodiment", "widowx", "--task", "indoor"], "tabletop tasks")):
        assert main(["sim", "record", *bad, "--episodes", "1", "--out", str(tmp_path)]) == 2
        assert words in capsys.readouterr().err
    assert main(["sim", "record", "--embodiment", "locobot", "--task", "trail", "--episodes",
                 "1", "--out", str(tmp_path)]) == 1  # exists
    assert "--overwrite" in capsys.readouterr().err


def test_cli_records_excursions_for_gnm_robots_only(tmp_path, capsys):
    args = ["sim", "record", "--task", "trail", "--episodes", "2", "--image-size", "24"]
    assert main([*args, "--embodiment", "jackal", "--out", str(tmp_path / "steady")]) == 0
    assert main([*args, "--embodiment", "jackal", "--out", str(tmp_path / "drift"),
                 "--excursions", "1.0", "--sidesteps", "0.5", "--looks", "0.25"]) == 0
    info = json.loads((tmp_path / "drift" / "sim_jackal_trail" / "sim_info.json").read_text())
    assert info["excursion_rate"] == 1.0 and info["sidestep_share"] == 0.5
    assert info["look_share"] == 0.25 and info["corner_weight"] == 0.0
    assert info["expert_speed"] is None  # the robot's own
    steady, drift = (GnmReader(tmp_path / d / "sim_jackal_trail") for d in ("steady", "drift"))
    # the same seeds and routes, driven another way (a seed whose run failed is not written)
    refs = [{ref.episode_id: ref for ref in r.splits()["train"]} for r in (steady, drift)]
    both = sorted(set(refs[0]) & set(refs[1]))
    assert both
    one, two = (r.read(ids[both[0]]).steps["position"] for r, ids in zip((steady, drift), refs))
    assert np.allclose(one[0], two[0]) and not np.allclose(one[:20], two[:20])
    for embodiment, task, words in (("widowx", "two_object_reach", "not arms"),
                                    ("car", "road", "not the car")):
        for flag in ("--excursions", "--redraws", "--sidesteps", "--looks", "--expert-speed",
                     "--corner-weight"):
            assert main(["sim", "record", "--embodiment", embodiment, "--task", task,
                         "--episodes", "1", "--out", str(tmp_path / "bad"), flag, "0.2"]) == 2
            err = capsys.readouterr().err
            assert flag in err and words in err
    with pytest.raises(SystemExit):
        main([*args, "--embodiment", "jackal", "--out", str(tmp_path), "--excursions", "-1"])
    assert "--excursions: expected a number >= 0" in capsys.readouterr().err
    assert main([*args, "--embodiment", "jackal", "--out", str(tmp_path / "bad"),
                 "--sidesteps", "0.5"]) == 2  # a share of no excursions
    assert "sidestep_share: a share of the excursions" in capsys.readouterr().err
    assert main([*args, "--embodiment", "jackal", "--out", str(tmp_path / "bad"),
                 "--corner-weight", "2"]) == 2
    assert "corner_weight: says where excursions start; needs excursion_rate" in \
        capsys.readouterr().err
    assert main([*args, "--embodiment", "jackal", "--out", str(tmp_path / "bad"),
                 "--excursions", "0.2", "--sidesteps", "0.5", "--looks", "0.6"]) == 2
    assert "sidestep_share + look_share: must sum to at most 1" in capsys.readouterr().err
    assert main([*args[:-4], "--episodes", "1", "--image-size", "16", "--embodiment", "jackal",
                 "--out", str(tmp_path / "corners"), "--excursions", "0.2",
                 "--corner-weight", "2", "--keep-failures"]) == 0
    info = json.loads((tmp_path / "corners" / "sim_jackal_trail" / "sim_info.json").read_text())
    assert info["corner_weight"] == 2.0


def test_cli_records_redraws_the_same_drive_under_changing_looks(tmp_path):
    args = ["sim", "record", "--embodiment", "jackal", "--task", "trail", "--episodes", "1",
            "--image-size", "24"]
    assert main([*args, "--out", str(tmp_path / "steady")]) == 0
    assert main([*args, "--out", str(tmp_path / "looks"), "--redraws", "2"]) == 0
    info = json.loads((tmp_path / "looks" / "sim_jackal_trail" / "sim_info.json").read_text())
    assert info["redraw_rate"] == 2.0 and info["excursion_rate"] == 0.0
    steady, looks = (GnmReader(tmp_path / d / "sim_jackal_trail") for d in ("steady", "looks"))
    one, two = (r.read(r.splits()["train"][0]) for r in (steady, looks))
    np.testing.assert_array_equal(one.steps["position"], two.steps["position"])  # same drive
    first, second = (e.camera("image").decode_many(list(range(len(e.steps["position"]))))
                     for e in (one, two))
    np.testing.assert_array_equal(first[0], second[0])  # the same first look
    gaps = [np.abs(a.astype(int) - b).mean() for a, b in zip(first, second)]
    assert max(gaps) > 2.0  # later frames under other lights and camera jitter


def test_cli_records_runs_per_route_that_pass_the_same_places(tmp_path, capsys):
    from xembody.data.index import DatasetIndex
    from xembody.data.places import PlaceTable, read_places
    from xembody.data.registry import get_spec

    args = ["sim", "record", "--embodiment", "locobot", "--task", "indoor", "--episodes", "4",
            "--image-size", "24"]
    assert main([*args, "--out", str(tmp_path / "one")]) == 0
    assert main([*args[:-3], "20", *args[-2:], "--out", str(tmp_path / "two"),
                 "--runs-per-route", "2"]) == 0
    folder = tmp_path / "two" / "sim_locobot_indoor"
    info = json.loads((folder / "sim_info.json").read_text())
    assert info["runs_per_route"] == 2
    seeds = [e["seed"] for e in info["episodes"]]
    groups = read_places(folder)
    assert groups == {e["trajectory"]: str(e["layout_seed"]) for e in info["episodes"]}
    assert all(e["layout_seed"] == e["seed"] - e["seed"] % 2 for e in info["episodes"])
    steady, grouped = (GnmReader(tmp_path / d / "sim_locobot_indoor") for d in ("one", "two"))
    poses = {int(r.episode_id.split("_")[1]): grouped.read(r).steps["position"]
             for refs in grouped.splits().values() for r in refs}
    plain = {int(r.episode_id.split("_")[1]): steady.read(r).steps["position"]
             for refs in steady.splits().values() for r in refs}
    np.testing.assert_array_equal(poses[0], plain[0])  # a group's first run: an ordinary one
    # every tenth layout is held out with all its runs: no held-out run shares training places
    test = {r.episode_id for r in grouped.splits()["test"]}
    layouts = list(dict.fromkeys(groups.values()))
    assert len(layouts) >= 10 and test
    assert test == {t for t, g in groups.items() if layouts.index(g) % 10 == 9}
    assert 1 in seeds and 0 in seeds
    start_gap = np.linalg.norm(poses[1][0] - poses[0][0])
    assert 0.0 < start_gap < 0.6  # the same route from a start nearby (0.15 m per axis)
    assert np.linalg.norm(poses[1][-1] - poses[0][-1]) < 0.5  # to the same goal
    assert not np.allclose(poses[1][0], plain[1][0])  # not seed 1's own route
    # most of run 1's frames are within 0.2 m / 0.3 rad of a frame of run 0
    index = DatasetIndex(get_spec("sim_locobot"), folder, use_cache=False, val_fraction=0.0)
    entries = [e for e in index.entries["train"] + index.entries["val"]]
    table = PlaceTable(entries, groups, 0.2, 0.3)
    run1 = next(e for e in entries if e.ref.episode_id == "seed_0000001")
    matched = [len(table.candidates(run1, t)) > 0 for t in range(run1.length)]
    assert np.mean(matched) > 0.5
    for embodiment, task in (("widowx", "two_object_reach"), ("car", "road")):
        assert main(["sim", "record", "--embodiment", embodiment, "--task", task, "--episodes",
                     "1", "--out", str(tmp_path / "bad"), "--runs-per-route", "2"]) == 2
        assert "--runs-per-route" in capsys.readouterr().err


def test_cli_records_routes_per_layout_that_share_a_building(tmp_path, capsys):
    args = ["sim", "record", "--embodiment", "locobot", "--task", "indoor", "--image-size", "16"]
    assert main([*args, "--episodes", "1", "--out", str(tmp_path / "one")]) == 0
    assert main([*args, "--episodes", "4", "--out", str(tmp_path / "two"),
                 "--routes-per-layout", "2"]) == 0
    info = json.loads((tmp_path / "two" / "sim_locobot_indoor" / "sim_info.json").read_text())
    assert info["routes_per_layout"] == 2 and info["runs_per_route"] == 1
    assert all(e["layout_seed"] == e["seed"] - e["seed"] % 2 for e in info["episodes"])
    assert {e["seed"] for e in info["episodes"]} >= {0, 1}
    reader, plain = (GnmReader(tmp_path / d / "sim_locobot_indoor") for d in ("two", "one"))
    poses = {int(r.episode_id.split("_")[1]): reader.read(r).steps["position"]
             for refs in reader.splits().values() for r in refs}
    first = plain.read(plain.splits()["train"][0]).steps["position"]
    np.testing.assert_array_equal(poses[0], first)  # a group's first run: an ordinary one
    # run 1 drives layout 0 between places of its own
    gaps = (np.linalg.norm(poses[1][0] - poses[0][0]), np.linalg.norm(poses[1][-1] - poses[0][-1]))
    assert max(gaps) > 1.0, gaps
    assert main([*args, "--episodes", "2", "--out", str(tmp_path / "bad"),
                 "--routes-per-layout", "2", "--runs-per-route", "2"]) == 2
    assert "routes_per_layout: groups seeds by layout" in capsys.readouterr().err
    assert main(["sim", "record", "--embodiment", "widowx", "--task", "two_object_reach",
                 "--episodes", "1", "--out", str(tmp_path / "bad"),
                 "--routes-per-layout", "2"]) == 2
    assert "--routes-per-layout" in capsys.readouterr().err


def test_cli_record_map_and_expert(tmp_path, capsys):
    out = tmp_path / "hallway"
    assert main(["sim", "record-map", "--embodiment", "jackal", "--scene", "eval_hallway",
                 "--seed", "3", "--out", str(out), "--image-size", "24", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["nodes"] == len(TopologicalMap.load(out)) and summary["collisions"] == 0
    marked = tmp_path / "marked"
    assert main(["sim", "record-map", "--embodiment", "tello", "--scene",
                 "eval_kitchen+corner_markers", "--out", str(marked), "--image-size", "24",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scene"] == "eval_kitchen+corner_markers"
    with pytest.raises(SystemExit):
        main(["sim", "record-map", "--embodiment", "tello", "--scene", "indoor+corner_markers",
              "--out", str(tmp_path / "no")])
    assert "corner_markers is an option of the evaluation scenes" in capsys.readouterr().err
    assert main(["sim", "expert", "--embodiment", "go1", "--task", "eval_kitchen",
                 "--episodes", "2", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert (row["scene"], row["successes"], row["collision_episodes"]) == ("eval_kitchen", 2, 0)


def test_cli_list_names_the_mobile_robots_and_scenes(capsys):
    assert main(["sim", "list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    robots, scenes = listing["mobile_robots"], listing["scenes"]
    assert {"locobot", "jackal", "go1", "tello", "car", "mobile_aloha"} == set(robots)
    assert robots["tello"]["spec"] is None and robots["car"]["spec"] == "sim_car"
    assert scenes["eval_hallway"]["use"] == "evaluation"
    assert scenes["trail"]["use"] == "training data"


def test_gallery_shows_the_mobile_robots_and_their_grids(tmp_path):
    manifest = write_gallery(tmp_path, image_size=32, embodiments=["go1", "mobile_aloha"],
                             tasks=["trail", "egg_kitchen"], progress=False)
    assert manifest["episodes"] == [] and "overview" not in manifest  # no arm was asked for
    nav = manifest["navigation"]
    assert [(e["embodiment"], e["scene"]) for e in nav] == [("go1", "trail"),
                                                            ("mobile_aloha", "egg_kitchen")]
    for entry in nav:
        for view, name in entry["files"].items():
            image = np.asarray(Image.open(tmp_path / name))
            assert image.std() > 5, (entry["scene"], view)  # a real picture
            if view != "grid":
                assert image.shape == (32, 32, 3)
        assert entry["video"]["success"] and entry["video"]["collisions"] == 0
    assert set(nav[1]["files"]) == {"forward", "chase", "wrist", "grid"}
    grid = np.asarray(Image.open(tmp_path / nav[0]["files"]["grid"]))
    assert ((grid == (220, 30, 30)).all(axis=-1)).sum() > 50  # the planned path is drawn
    sheet = np.asarray(Image.open(tmp_path / "nav" / "overview.png"))
    assert sheet.shape == (2 * 32, 2 * 32, 3)
    # the aliasing of each route, as benchmarks/aliasing.py measures it
    from xembody.sim.navigation.scenes.aliasing import aliasing, route_images

    own = aliasing(route_images("go1", "trail", 0, size=64))
    assert nav[0]["aliasing"]["share"] == own.share and nav[0]["aliasing"]["nodes"] == own.nodes
    assert all(0 <= e["aliasing"]["aliased"] <= e["aliasing"]["nodes"] > 0 for e in nav)
    table = (tmp_path / "nav" / "aliasing.md").read_text()
    assert f"| go1 | trail | {own.nodes} | {own.aliased} |" in table
    assert not list(tmp_path.rglob(".*tmp*"))


def test_cli_route_spread_drives_later_runs_beside_the_route(tmp_path, capsys):
    from xembody.sim.navigation.grid import polyline_distance
    from xembody.sim.navigation.record import route_offset

    assert route_offset(0, 2, 0.5) == 0.0 and route_offset(2, 2, 0.5) == 0.0  # group firsts
    offsets = [route_offset(s, 4, 0.5) for s in range(1, 400) if s % 4]
    assert max(np.abs(offsets)) <= 0.5 and min(offsets) < -0.4 and max(offsets) > 0.4
    assert route_offset(5, 4, 0.5) == route_offset(5, 4, 0.5)  # from the seed alone
    assert route_offset(5, 4, 0.0) == 0.0

    args = ["sim", "record", "--embodiment", "locobot", "--task", "indoor", "--episodes", "4",
            "--image-size", "16", "--runs-per-route", "2"]
    assert main([*args, "--route-spread", "0.4", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "sim_locobot_indoor"
    assert json.loads((folder / "sim_info.json").read_text())["route_spread"] == 0.4
    reader = GnmReader(folder)
    poses = {int(r.episode_id.split("_")[1]): reader.read(r).steps["position"]
             for refs in reader.splits().values() for r in refs}
    for first, later in ((0, 1), (2, 3)):
        gap = np.median(polyline_distance(poses[later], poses[first]))
        wanted = abs(route_offset(later, 2, 0.4))
        # beside the route by about its offset (less where the free space narrows it)
        assert 0.5 * wanted - 0.05 < gap < wanted + 0.1, (later, gap, wanted)
    capsys.readouterr()
    assert main([*args[:-2], "--route-spread", "0.4", "--out", str(tmp_path / "x")]) == 2
    assert "--route-spread: spreads the later runs of a route; needs --runs-per-route" in (
        capsys.readouterr().err)
