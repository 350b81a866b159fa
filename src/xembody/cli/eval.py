"""``xembody eval``: closed-loop evaluation on the simulator's tasks."""

from __future__ import annotations

import json
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="closed-loop evaluation of a checkpoint on the simulated tasks",
        description="Run seeded episodes of the paper's tasks in the simulator and write "
                    "results.json, a markdown table shaped like the paper's, bar plots and "
                    "rollout videos. --agent expert / random run the harness's references.")
    p.add_argument("--checkpoint", help="checkpoint directory (or run folder)")
    p.add_argument("--agent", choices=["policy", "expert", "random"], default="policy",
                   help="policy (default, needs --checkpoint), or the expert / random references")
    p.add_argument("--suite", default="manipulation",
                   help="manipulation | navigation | mobile_manipulation | all (default manipulation)")
    p.add_argument("--task", action="append", metavar="ROBOT/TASK",
                   help="run only this task of the suite, e.g. locobot/eval_hallway (repeatable)")
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes per task (default 20)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--dataset", help="training dataset whose action units the policy uses, "
                                     "and whose robot it acts as for a model with "
                                     "model.dataset_tokens (default sim_<embodiment>)")
    p.add_argument("--camera", default="wrist", help="camera role the policy sees (default wrist)")
    p.add_argument("--node-spacing", type=float, default=1.0, metavar="SECONDS",
                   help="navigation: seconds of route between the map nodes the navigator "
                        "follows (default 1.0, NoMaD's map spacing; 0 = every node of the 4 Hz map)")
    p.add_argument("--lost-distance", type=float, metavar="STEPS",
                   help="navigation: when every candidate node reads at least this many steps "
                        "(twice in a row), search the nodes ahead (default: never; e.g. 14 for "
                        "a head trained on goals 0-20 with sampling.navigation_far_goal_prob)")
    p.add_argument("--search-ahead", type=int, metavar="NODES",
                   help="navigation: followed nodes ahead that the lost search covers "
                        "(default: up to the goal)")
    p.add_argument("--close-threshold", type=float, default=3.0, metavar="STEPS",
                   help="navigation: predicted steps under which a map node counts as reached "
                        "(default 3, NoMaD's); a head whose reading of the node it stands on "
                        "is higher (`xembody model probe-distance`, g = 0) needs more")
    p.add_argument("--waypoints", choices=["first", "mean"], default="first",
                   help="navigation: follow the first of the 8 sampled waypoint chunks "
                        "(default, NoMaD's) or their mean (steadier while the head's samples "
                        "still scatter)")
    p.add_argument("--subgoal-lead", type=int, default=0, metavar="NODES",
                   help="navigation: aim this many followed nodes beyond NoMaD's subgoal "
                        "(default 0, NoMaD's); for a head that reads the node it stands on as "
                        "a few steps, so that at a corner the subgoal shows the turn")
    p.add_argument("--waypoint-spacing", type=float, metavar="METRES",
                   help="navigation: metres per step the policy's waypoints are scaled with "
                        "(default: the --dataset's metric_waypoint_spacing); lower drives "
                        "slower along the same path shape, NoMaD's MAX_V / RATE per robot")
    p.add_argument("--view-shift-max", type=int, default=0, metavar="PX",
                   help="navigation: also compare each map node's image shifted sideways by up "
                        "to this many pixels (steps of 4), a node reading its least over the "
                        "shifts, so that a camera turned a little from the map's heading still "
                        "finds its place (default 0: the images as they are, NoMaD's)")
    p.add_argument("--oracle", choices=["waypoints", "distances"],
                   help="navigation, with --agent policy: take this output from the true state "
                        "instead of the checkpoint, to see which fails in closed loop: "
                        "'waypoints' (the distance head localizes, the true route drives) or "
                        "'distances' (the true pose localizes, the action head drives)")
    p.add_argument("--image-size", type=int, help="rendered image size (default: the model's)")
    p.add_argument("--videos", type=int, default=2, help="episodes per task saved as mp4 (default 2)")
    p.add_argument("--seed-start", type=int, help="first evaluation seed (default 100000)")
    p.add_argument("--references", action="store_true",
                   help="also run the expert and random references on the same seeds, into "
                        "the same report (rows of the table, bars of the plots)")
    p.add_argument("--out", type=Path, default=Path("runs/eval"), help="report folder")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args) -> int:
    from xembody.config import ConfigError
    from xembody.eval.agents import AgentSpec
    from xembody.eval.report import write_report
    from xembody.eval.run import EVAL_SEED_START, evaluate
    from xembody.eval.suites import select_tasks, suite_tasks

    if args.agent == "policy" and not args.checkpoint:
        raise ConfigError("--checkpoint: required with --agent policy")
    if not args.node_spacing >= 0:
        raise ConfigError(f"--node-spacing: must be >= 0 seconds, got {args.node_spacing}")
    if args.lost_distance is not None and not args.lost_distance > 0:
        raise ConfigError(f"--lost-distance: must be > 0 steps, got {args.lost_distance}")
    if args.search_ahead is not None and args.search_ahead < 1:
        raise ConfigError(f"--search-ahead: must be >= 1 node, got {args.search_ahead}")
    if not args.close_threshold > 0:
        raise ConfigError(f"--close-threshold: must be > 0 steps, got {args.close_threshold}")
    if args.subgoal_lead < 0:
        raise ConfigError(f"--subgoal-lead: must be >= 0 nodes, got {args.subgoal_lead}")
    if args.waypoint_spacing is not None and not args.waypoint_spacing > 0:
        raise ConfigError(f"--waypoint-spacing: must be > 0 metres, got {args.waypoint_spacing}")
    if args.view_shift_max < 0:
        raise ConfigError(f"--view-shift-max: must be >= 0 pixels, got {args.view_shift_max}")
    if args.oracle and args.agent != "policy":
        raise ConfigError(f"--oracle: replaces an output of a policy; --agent {args.agent} "
                          "has no model outputs to replace")
    spec = AgentSpec(args.agent, checkpoint=args.checkpoint, dataset=args.dataset,
                     camera=args.camera, node_spacing_s=args.node_spacing,
                     lost_distance=args.lost_distance, search_ahead=args.search_ahead,
                     close_threshold=args.close_threshold, waypoints=args.waypoints,
                     subgoal_lead=args.subgoal_lead, waypoint_spacing=args.waypoint_spacing,
                     view_shift_max=args.view_shift_max, oracle=args.oracle)
    try:
        tasks = select_tasks(suite_tasks(args.suite), args.task)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if args.oracle and any(t.suite == "manipulation" for t in tasks):
        raise ConfigError(f"--oracle: replaces a navigation output (waypoints or distances); "
                          f"the {args.suite} suite has manipulation tasks "
                          f"({', '.join(t.key for t in tasks if t.suite == 'manipulation')}); "
                          "use --suite navigation")
    image_size = args.image_size or 64
    if args.agent == "policy":
        from xembody.deploy.policy import Policy

        policy = Policy.from_pretrained(args.checkpoint)
        image_size = args.image_size or policy.config.image_size
        if any(t.suite != "manipulation" for t in tasks) and not any(
                d.spec.is_navigation for d in policy.datasets.values()):
            raise ConfigError(f"--checkpoint {args.checkpoint}: trained without navigation data "
                              f"({sorted(policy.datasets)}); the {args.suite} suite navigates "
                              "by a map with the distance head, which it never trained")
    seed_start = EVAL_SEED_START if args.seed_start is None else args.seed_start
    agents = [spec]
    if args.references:
        agents += [AgentSpec(kind, node_spacing_s=args.node_spacing) for kind in ("expert", "random")
                   if kind != args.agent]
    results = [evaluate(tasks, agent, args.episodes, workers=args.workers, image_size=image_size,
                        videos=args.videos if agent is spec else 0, out=args.out,
                        seed_start=seed_start)
               for agent in agents]
    files = write_report(results, args.out, title=f"xembody eval ({args.suite})")
    print(Path(files["table"]).read_text())
    print(json.dumps(files, indent=1))
    return 0
