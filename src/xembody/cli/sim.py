"""``xembody sim ...``: the simulated world (record datasets, gallery, checks)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from xembody.cli.extras import EXTRAS, missing_package_message


def _size(text: str) -> int:
    value = int(text)
    if not 16 <= value <= 512:
        raise argparse.ArgumentTypeError(f"image size must be 16..512 pixels, got {value}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {value}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text}")
    return value


def _register_unavailable(subparsers, missing: str) -> None:
    """Without the sim extra every other command still works; ``xembody sim ...`` says why
    it cannot run instead of breaking the whole command line."""
    sim = subparsers.add_parser("sim", help=f"the simulated world (unavailable: needs {missing})")
    sim.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)

    def unavailable(args) -> int:
        print(f"error: {missing_package_message(missing, 'xembody sim')}", file=sys.stderr)
        return 1

    sim.set_defaults(func=unavailable)


def register(subparsers) -> None:
    try:
        from xembody.sim.manipulation.arms import EMBODIMENTS
        from xembody.sim.manipulation.tasks import TASKS
        from xembody.sim.mobile_manipulation import EMBODIMENT as ALOHA
        from xembody.sim.mobile_manipulation import SCENE as EGG_SCENE
        from xembody.sim.navigation.robots import ROBOTS
        from xembody.sim.navigation.scenes import SCENES, TRAINING_SCENES
    except ModuleNotFoundError as exc:
        if EXTRAS.get(exc.name) != "sim":
            raise
        _register_unavailable(subparsers, exc.name)
        return

    sim = subparsers.add_parser(
        "sim", help="the simulated world: record datasets, render a gallery, check specs",
        description="MuJoCo arms, mobile robots, tasks and scenes with scripted experts that "
                    "write real RLDS, GNM and BDD100K datasets (see docs/sim.md).")
    sim.set_defaults(func=lambda args: sim.print_help() or 2)
    sub = sim.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    arms, tasks = sorted(EMBODIMENTS), sorted(TASKS)
    mobile = [r for r, robot in ROBOTS.items() if robot.training_scenes]

    p = sub.add_parser("record", help="record scripted-expert episodes as a dataset",
                       description="Arms: write OUT/sim_<embodiment>_<task>/1.0.0 in the TFDS "
                                   "layout (readable by tensorflow_datasets and xembody's RLDS "
                                   "reader). Mobile robots: OUT/sim_<robot>_<scene> in the GNM "
                                   "layout (with OUT/data_splits/...); the car: "
                                   "OUT/sim_car_road in the BDD100K layout. Episode i is the "
                                   "i-th successful seed from --seed-start; the result does not "
                                   "depend on --workers.")
    p.add_argument("--embodiment", required=True, choices=arms + mobile)
    p.add_argument("--task", required=True, choices=tasks + list(TRAINING_SCENES),
                   help="a tabletop task (arms) or a training scene (mobile robots)")
    p.add_argument("--episodes", required=True, type=_positive, help="number of episodes")
    p.add_argument("--out", required=True, type=Path, help="data dir (the dataset goes below it)")
    p.add_argument("--workers", type=_positive, default=1, help="recording processes (default 1)")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--image-size", type=_size, default=None,
                   help="square image size (default 64 for arms, 96 for mobile robots)")
    p.add_argument("--gps-rate-hz", type=float, default=None,
                   help="car only: GPS fixes per second (default: one per 4 Hz step; 1 = the "
                        "BDD100K release's rate)")
    p.add_argument("--no-randomize", action="store_true", help="turn domain randomization off")
    p.add_argument("--excursions", type=_non_negative, default=0.0, metavar="PER_SECOND",
                   help="GNM robots only: the expert drifts off its path this often (per second "
                        "of driving, e.g. 0.2) and steers back, so the data shows recoveries "
                        "(DART-style; default 0); each step of a drift is flagged in "
                        "traj_data.pkl's 'drift', and training learns the steering back, not "
                        "the drift (sampling.imitate_drift)")
    p.add_argument("--expert-speed", type=float, metavar="M/S",
                   help="GNM robots only: the expert cruises at this speed (times a "
                        "per-episode 0.85-1.1) instead of the robot's own, e.g. 0.35 (the "
                        "LoCoBot's) for every robot so that a 4 Hz step is as long for each")
    p.add_argument("--sidesteps", type=float, default=0.0, metavar="SHARE",
                   help="GNM robots only: this share of the excursions (0-1) are sidesteps: "
                        "the turn is held, then undone by as long a turn the other way, so the "
                        "robot ends beside its path facing along it and the steering back "
                        "shows recovery from an offset alone (default 0; needs --excursions)")
    p.add_argument("--looks", type=float, default=0.0, metavar="SHARE",
                   help="GNM robots only: this share of the excursions (0-1; with --sidesteps "
                        "at most 1 together) are looks: the robot stops, turns on the spot by "
                        "0.2-0.6 rad and back, so the data shows one place from several "
                        "headings a few steps apart (default 0; needs --excursions)")
    p.add_argument("--corner-weight", type=_non_negative, default=0.0, metavar="W",
                   help="GNM robots only: an excursion starts at a path point with probability "
                        "proportional to 1 + W * bend / mean bend (bend: how far the path "
                        "turns over the next second), as many per run as without it, so the "
                        "data shows recoveries in the corners too (default 0: uniform; needs "
                        "--excursions)")
    p.add_argument("--redraws", type=_non_negative, default=0.0, metavar="PER_SECOND",
                   help="GNM robots only: the lights and the camera jitter are drawn anew this "
                        "often (per second, e.g. 0.25), so a trajectory's frames differ the way "
                        "a map and a later run do (default 0: one draw per trajectory)")
    p.add_argument("--runs-per-route", type=_positive, default=1, metavar="K",
                   help="GNM robots only: groups of K consecutive seeds drive one layout's "
                        "route (the first as usual, the others from a start within 0.15 m / "
                        "0.1 rad of it, each with its own look and expert noise), so frames of "
                        "different runs show the same places, as a map and a later run do "
                        "(for sampling.navigation_place_goal_prob; default 1: a layout per "
                        "trajectory)")
    p.add_argument("--routes-per-layout", type=_positive, default=1, metavar="K",
                   help="GNM robots only: groups of K consecutive seeds share the layout of the "
                        "group's first seed, each run with a route of its own, so one "
                        "building's corridors are driven between other places and in other "
                        "directions and the same view leads on to more than one label (the "
                        "goal image says which); not with --runs-per-route (default 1)")
    p.add_argument("--route-spread", type=_non_negative, default=0.0, metavar="METRES",
                   help="GNM robots, with --runs-per-route: each later run of a route drives "
                        "up to this far beside it (drawn per run, narrowed where the free "
                        "space is), so the runs pass its places apart all along it, as a robot "
                        "that strays from a map's route does (default 0: on the route)")
    p.add_argument("--keep-failures", action="store_true",
                   help="also keep episodes whose expert failed (flagged in episode_metadata)")
    p.add_argument("--episodes-per-shard", type=_positive, default=100,
                   help="RLDS shard size (arms; default 100)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("record-map", help="drive a route and save it as a topological map",
                       description="Drive the expert along the route of an evaluation scene's "
                                   "layout SEED and save the forward images at 4 Hz (with the "
                                   "true poses, for scoring) as a topological map folder, the "
                                   "layout deploy's navigator reads; mobile_aloha records in "
                                   f"{EGG_SCENE}, ending where its arm takes over.")
    p.add_argument("--embodiment", required=True, choices=sorted(ROBOTS) + [ALOHA])
    p.add_argument("--scene", required=True, type=_scene_name,
                   help=f"one of {list(SCENES) + [EGG_SCENE]}; the evaluation scenes take "
                        "+corner_markers (bright markers at the corners, as the paper's Tello "
                        "runs), e.g. eval_hallway+corner_markers")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--out", required=True, type=Path, help="the map folder")
    p.add_argument("--image-size", type=_size, default=96, help="default 96")
    p.add_argument("--no-randomize", action="store_true",
                   help="record under the scene's own lights and camera (default: a look drawn "
                        "from the seed, as every recorded and evaluated run has)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_record_map)

    p = sub.add_parser("gallery", help="PNGs of every robot, task and scene, and videos",
                       description="Write first frames and goal images of every arm and task "
                                   "from every camera, forward and chase views and occupancy "
                                   "grids of every mobile robot in its scenes, contact sheets, "
                                   "expert videos and the generated MJCF scenes.")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--image-size", type=_size, default=128, help="default 128")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--embodiment", action="append", choices=arms + sorted(ROBOTS) + [ALOHA],
                   help="only these (repeatable)")
    p.add_argument("--task", action="append", choices=tasks + list(SCENES) + [EGG_SCENE],
                   help="only these tasks or scenes (repeatable)")
    p.set_defaults(func=cmd_gallery)

    p = sub.add_parser("list", help="the embodiments and tasks")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("check-frames", help="check specs' axis mappings in the camera images",
                       description="Command unified +x and +y through each arm's registry spec "
                                   "and measure the motion in its images; exit 1 on a mismatch.")
    p.add_argument("--embodiment", action="append", choices=arms, help="default: all")
    p.add_argument("--spec", help="spec name or YAML file to check (default: sim_<embodiment>)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check_frames)

    p = sub.add_parser("expert", help="success rate of the scripted expert on seeded episodes",
                       description="Arms: success per task. Mobile robots: goal reached without "
                                   "a collision, per scene. mobile_aloha: the whole Egg "
                                   "Nav/Pick/Place task, with per-phase success.")
    p.add_argument("--embodiment", default="widowx", choices=arms + sorted(ROBOTS) + [ALOHA])
    p.add_argument("--task", action="append",
                   choices=tasks + list(SCENES) + [EGG_SCENE],
                   help="tasks or scenes (default: all of the embodiment's)")
    p.add_argument("--episodes", type=_positive, default=20)
    p.add_argument("--seed-start", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_expert)


def cmd_record(args) -> int:
    import time

    from xembody.sim.manipulation.arms import EMBODIMENTS

    start = time.perf_counter()
    arm = args.embodiment in EMBODIMENTS
    try:
        if arm:
            refs, path = _record_arm(args)
        else:
            refs, path = _record_mobile(args)
    except FileExistsError as exc:
        print(f"error: {exc}; pass --overwrite to replace it", file=sys.stderr)
        return 1
    except (ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seconds = time.perf_counter() - start
    steps = sum(r.length for r in refs)
    summary = {"path": str(path), "episodes": len(refs), "steps": steps,
               "seconds": round(seconds, 2), "frames_per_s": round(steps / seconds, 1)}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {path}: {len(refs)} episodes, {steps} steps in {seconds:.1f} s "
              f"({steps / seconds:.0f} frames/s)")
    return 0


def _refuse_gnm_only_flags(args, who: str) -> None:
    for flag, value in (("--excursions", args.excursions), ("--redraws", args.redraws),
                        ("--runs-per-route", args.runs_per_route != 1),
                        ("--routes-per-layout", args.routes_per_layout != 1),
                        ("--route-spread", args.route_spread), ("--sidesteps", args.sidesteps),
                        ("--looks", args.looks), ("--corner-weight", args.corner_weight),
                        ("--expert-speed", args.expert_speed is not None)):
        if value:
            raise ValueError(f"{flag}: only the GNM robots record them, not {who}")


def _record_arm(args):
    from xembody.data.formats.rlds import RldsReader
    from xembody.sim.manipulation.tasks import TASKS
    from xembody.sim.record import record_dataset

    if args.task not in TASKS:
        raise ValueError(f"--task {args.task}: arms do tabletop tasks {sorted(TASKS)}")
    _refuse_gnm_only_flags(args, "arms")
    size = args.image_size or 64
    path = record_dataset(args.embodiment, args.task, args.episodes, args.out,
                          workers=args.workers, seed_start=args.seed_start,
                          image_size=(size, size), randomize=not args.no_randomize,
                          keep_failures=args.keep_failures,
                          episodes_per_shard=args.episodes_per_shard, overwrite=args.overwrite)
    return RldsReader(path).splits()["train"], path


def _record_mobile(args):
    from xembody.data.formats import open_dataset
    from xembody.data.registry import get_spec
    from xembody.sim.navigation.record import record_dataset

    size = args.image_size or 96
    if args.embodiment == "car":
        _refuse_gnm_only_flags(args, "the car")
        extra = {"gps_rate_hz": args.gps_rate_hz}
    else:
        if args.gps_rate_hz is not None:
            raise ValueError("--gps-rate-hz: only the car records GPS")
        if args.route_spread and args.runs_per_route < 2:
            raise ValueError("--route-spread: spreads the later runs of a route; needs "
                             "--runs-per-route 2 or more")
        extra = {"excursion_rate": args.excursions, "redraw_rate": args.redraws,
                 "runs_per_route": args.runs_per_route, "route_spread": args.route_spread,
                 "routes_per_layout": args.routes_per_layout,
                 "sidestep_share": args.sidesteps, "expert_speed": args.expert_speed,
                 "look_share": args.looks, "corner_weight": args.corner_weight}
    path = record_dataset(args.embodiment, args.task, args.episodes, args.out,
                          workers=args.workers, seed_start=args.seed_start,
                          image_size=(size, size), randomize=not args.no_randomize,
                          keep_failures=args.keep_failures, overwrite=args.overwrite, **extra)
    spec = get_spec(f"sim_{args.embodiment}")
    reader = open_dataset(path, spec.format, **spec.source.reader_options)
    return [r for refs in reader.splits().values() for r in refs], path


def _scene_name(value: str) -> str:
    """argparse type: a scene name with its options (``eval_hallway+corner_markers``)."""
    from xembody.sim.mobile_manipulation import SCENE as EGG_SCENE
    from xembody.sim.navigation.scenes import parse_scene_name

    if value == EGG_SCENE:
        return value
    try:
        parse_scene_name(value)
    except (KeyError, ValueError) as exc:
        raise argparse.ArgumentTypeError(str(exc).strip('"')) from None
    return value


def cmd_record_map(args) -> int:
    from xembody.sim.navigation.record import record_map

    size = (args.image_size, args.image_size)
    try:
        summary = record_map(args.embodiment, args.scene, args.seed, args.out, image_size=size,
                             randomize=not args.no_randomize)
    except (ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {summary['path']}: {summary['nodes']} nodes over "
              f"{summary['length_m']:.1f} m in {args.scene} (layout {args.seed}), "
              f"{summary['collisions']} collisions")
    return 0 if summary["success"] else 1


def cmd_gallery(args) -> int:
    from xembody.sim.gallery import write_gallery

    manifest = write_gallery(args.out, image_size=args.image_size, seed=args.seed,
                             embodiments=args.embodiment, tasks=args.task)
    nav = manifest.get("navigation", [])
    files = sum(len(e["files"]) for e in manifest["episodes"] + nav)
    videos = len(manifest["videos"]) + sum("video" in e for e in nav)
    print(f"wrote {files} images and {videos} videos to {args.out}")
    return 0


def cmd_list(args) -> int:
    from xembody.sim.catalogue import catalogue

    everything = catalogue()
    if args.json:
        print(json.dumps(everything, indent=2))
        return 0
    print("embodiments:")
    for name, info in everything["embodiments"].items():
        print(f"  {name:13s} {info['control_rate_hz']:4g} Hz  cameras {'+'.join(info['cameras'])}"
              f"  spec {info['spec']}\n      {info['description']}")
    print("tasks:")
    for name, info in everything["tasks"].items():
        kind = "evaluation" if info["evaluation"] else "training data"
        print(f"  {name:22s} ({kind}, {info['time_limit_s']:g} s) {info['description']}")
    print("mobile robots:")
    for name, info in everything["mobile_robots"].items():
        spec = f"  spec {info['spec']}" if info["spec"] else "  (never in training data)"
        print(f"  {name:13s} {info['control_rate_hz']:4g} Hz  [{info['action']}]{spec}\n"
              f"      {info['description']}")
    print("scenes:")
    for name, info in everything["scenes"].items():
        print(f"  {name:14s} ({info['use']}) {info['stands_in_for']}")
    return 0


def cmd_check_frames(args) -> int:
    from xembody.data.registry import get_spec
    from xembody.sim.frame_check import check_frames
    from xembody.sim.manipulation.arms import EMBODIMENTS

    results = []
    for name in args.embodiment or sorted(EMBODIMENTS):
        results += check_frames(name, get_spec(args.spec or f"sim_{name}"))
    if args.json:
        print(json.dumps([r.to_json() for r in results], indent=2))
    else:
        for r in results:
            print(f"{r.embodiment:13s} {r.spec:18s} {r.camera:12s} +{r.axis}: moved "
                  f"({r.shift[0]:+6.1f} down, {r.shift[1]:+6.1f} right) px, expected direction "
                  f"({r.expected[0]:+.2f}, {r.expected[1]:+.2f}), cos {r.cosine:+.3f} "
                  f"{'ok' if r.ok else 'MISMATCH'}")
    return 0 if all(r.ok for r in results) else 1


def cmd_expert(args) -> int:
    from xembody.sim.manipulation.arms import EMBODIMENTS

    if args.embodiment not in EMBODIMENTS:
        return _mobile_expert(args)
    from xembody.sim.expert_eval import expert_success

    rows = [expert_success(args.embodiment, task, args.episodes, seed_start=args.seed_start)
            for task in (args.task or _all_tasks())]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for row in rows:
            print(f"{row['embodiment']} {row['task']:22s} {row['successes']}/{row['episodes']} "
                  f"({100 * row['success_rate']:.0f}%, 95% CI {100 * row['ci95'][0]:.0f}-"
                  f"{100 * row['ci95'][1]:.0f}%), {row['mean_steps']:.1f} steps, "
                  f"{row['collision_episodes']} episodes with collisions")
    return 0


def _mobile_expert(args) -> int:
    from xembody.sim.expert_eval import mobile_expert_success
    from xembody.sim.navigation.robots import ROBOTS
    from xembody.sim.navigation.scenes import EVALUATION_SCENES

    if args.embodiment in ROBOTS:
        robot = ROBOTS[args.embodiment]
        default = list(robot.training_scenes) + (
            list(EVALUATION_SCENES) if robot.kind != "ackermann" else [])
    else:
        default = ["egg_kitchen"]
    try:
        rows = [mobile_expert_success(args.embodiment, scene, args.episodes,
                                      seed_start=args.seed_start)
                for scene in (args.task or default)]
    except (ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        phases = "".join(f", {k} {v}/{row['episodes']}" for k, v in row.get("phases", {}).items())
        print(f"{row['embodiment']} {row['scene']:14s} {row['successes']}/{row['episodes']} "
              f"({100 * row['success_rate']:.0f}%, 95% CI {100 * row['ci95'][0]:.0f}-"
              f"{100 * row['ci95'][1]:.0f}%), {row['mean_steps']:.1f} steps, "
              f"{row['collision_episodes']} episodes with collisions{phases}")
    return 0


def _all_tasks() -> list[str]:
    from xembody.sim.manipulation.tasks import TASKS

    return list(TASKS)
