"""``xembody model ...``: inspect model presets and what a trained model's embedding holds."""

from __future__ import annotations

import json


def register(subparsers) -> None:
    model = subparsers.add_parser("model", help="inspect model architectures and presets")
    sub = model.add_subparsers(dest="model_command", metavar="SUBCOMMAND")
    model.set_defaults(func=lambda args: model.print_help() or 2)

    summary = sub.add_parser(
        "summary",
        help="parameters per component and FLOPs per sample of a model preset",
        description="Build a preset on the meta device (no memory, no weights) and report its "
                    "trainable parameters per component and its FLOPs per sample for one "
                    "training forward and for a full sampling chain.",
    )
    summary.add_argument("--preset", required=True,
                         help="preset name (cpu-tiny, cpu-small, paper-27m ... paper-186m)")
    summary.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="KEY=VALUE",
                         help="override a config field, e.g. --set image_size=128 (repeatable)")
    summary.add_argument("--json", action="store_true", help="print machine-readable JSON")
    summary.set_defaults(func=_summary)

    emb = sub.add_parser(
        "embedding",
        help="how much of the steps-to-goal a checkpoint's embedding holds (the paper's "
             "Embedding Analysis, R^2)",
        description="Cut held-out episodes of a mixture into (history, goal) pairs as in "
                    "training, encode each to the embedding the heads read, and fit a linear "
                    "map to the temporal distance: r2_in_sample is the paper's CCA figure, "
                    "r2_held_out fits on half the episodes and scores the other half. Compare "
                    "checkpoints on the same --mixture (e.g. manipulation alone against "
                    "co-trained with navigation).")
    emb.add_argument("--checkpoint", required=True, help="checkpoint directory (or run folder)")
    emb.add_argument("--mixture", required=True, help="mixture YAML whose episodes to probe")
    emb.add_argument("--dataset", action="append", metavar="NAME",
                     help="only this dataset of the mixture (repeatable; default all)")
    emb.add_argument("--split", choices=["val", "train"], default="val",
                     help="episodes to probe (default val: never trained on)")
    emb.add_argument("--episodes", type=int, default=64, help="episodes per dataset (default 64)")
    emb.add_argument("--per-episode", type=int, default=16, help="pairs per episode (default 16)")
    emb.add_argument("--seed", type=int, default=0)
    emb.add_argument("--out", help="also write the rows as JSON to this file")
    emb.add_argument("--json", action="store_true", help="print JSON instead of a table")
    emb.set_defaults(func=_embedding)

    probe = sub.add_parser(
        "probe-distance",
        help="does the distance head localize? its readings along expert runs through a map",
        description="Record a map of each probed layout with the expert, drive more expert "
                    "runs along the same route (perturbed starts, their own looks), and read "
                    "the checkpoint's distance head from each run's history: to the run's own "
                    "frame g steps on, to the map node g nodes past the robot's, and to every "
                    "node of the map (whole-map arg-min within --tolerance nodes of the "
                    "robot's node = localized). Targets: medians g=0 under 2, g=5 in 3-7, "
                    "g=10 in 7-13, g=20 above 15; 90%% of poses localized.")
    _probe_arguments(probe, layouts=2)
    probe.add_argument("--runs", type=int, default=2, help="runs per layout besides the map's")
    probe.add_argument("--stride", type=int, default=4, help="probe every N-th step of a run")
    probe.add_argument("--tolerance", type=int, default=2,
                       help="nodes off that still count as localized (default 2)")
    probe.set_defaults(func=_probe_distance)

    steer = sub.add_parser(
        "probe-steering",
        help="does the action head steer back to the route? its waypoints from poses beside it",
        description="Record a map of each probed layout with the expert; at every "
                    "--place-stride-th node put the robot on the route turned by each yaw "
                    "offset and shifted by each lateral offset, and read the checkpoint's "
                    "waypoints towards the node --goal-ahead nodes on next to the oracle's "
                    "(the route from the same pose). Fits the last waypoint's lateral "
                    "coordinate to the offsets for both; recovery = the policy's yaw gain over "
                    "the oracle's (1 = steers back as the route asks, 0 = straight on).")
    _probe_arguments(steer, layouts=1)
    steer.add_argument("--place-stride", type=int, default=24,
                       help="probe every N-th map node (default 24)")
    steer.add_argument("--goal-ahead", type=int, default=4,
                       help="the goal is the map node this many nodes on (default 4: the "
                            "navigator's next followed node at 1 s spacing)")
    steer.add_argument("--by-node", action="store_true",
                       help="also print the gains per probed node (always in --out's JSON): "
                            "where along the route the head steers back")
    steer.set_defaults(func=_probe_steering)

    fit = sub.add_parser(
        "probe-fit",
        help="does the distance head read its own training pairs? underfit or not generalizing",
        description="Cut pairs from recorded navigation episodes as training does (the "
                    "history at step t, the same episode's frame t+g as the goal, labelled g) "
                    "and read the distance head on them, per offset g, from steps on the "
                    "route (path) and from the steps of an excursion (drift: the view turned "
                    "away, the goal the route ahead). --split train reads the episodes the "
                    "checkpoint trained on, val the held-out ones: a head that reads both "
                    "alike and badly is underfit; one that reads train well does not "
                    "generalize. Uses the checkpoint's own training mixture unless --mixture.")
    fit.add_argument("--checkpoint", required=True, help="checkpoint directory (or run folder)")
    fit.add_argument("--mixture", help="mixture YAML (default: the checkpoint's training mixture)")
    fit.add_argument("--dataset", action="append", metavar="NAME",
                     help="only this navigation dataset (repeatable; default all)")
    fit.add_argument("--split", choices=["train", "val"], default="train",
                     help="episodes to read (default train: the pairs it learnt from)")
    fit.add_argument("--episodes", type=int, default=32, help="episodes per dataset (default 32)")
    fit.add_argument("--per-episode", type=int, default=8,
                     help="steps per kind (path, drift) per episode (default 8)")
    fit.add_argument("--offsets", type=int, nargs="+", default=[0, 2, 5, 10, 15, 20],
                     metavar="G", help="goal offsets in steps (default 0 2 5 10 15 20)")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--out", help="also write the result as JSON to this file")
    fit.add_argument("--json", action="store_true", help="print JSON instead of a table")
    fit.set_defaults(func=_probe_fit)

    val = sub.add_parser(
        "validate",
        help="a checkpoint's validation figures on held-out episodes, as training logs them",
        description="Run training's validation on a checkpoint's EMA weights: action MSE, "
                    "distance MAE (goal shown and hidden, per domain), the distance to another "
                    "held-out run's frame of the place, and navigation's turn gain "
                    "(docs/training.md). Uses the checkpoint's own training config and "
                    "mixture unless --config / --mixture name others.")
    val.add_argument("--checkpoint", required=True, help="checkpoint directory (or run folder)")
    val.add_argument("--config", help="training YAML whose data and sampling to use (default: "
                                      "the checkpoint's own)")
    val.add_argument("--mixture", help="mixture YAML (default: the training config's)")
    val.add_argument("--samples", type=int, default=512,
                     help="held-out samples (default 512; training uses val_samples)")
    val.add_argument("--batch", type=int, default=64, help="batch size (default 64)")
    val.add_argument("--out", help="also write the figures as JSON to this file")
    val.add_argument("--json", action="store_true", help="print JSON")
    val.set_defaults(func=_validate)


def _emit_json(args, result: dict) -> bool:
    """Write ``result`` to ``--out`` if given; print it and return True with ``--json``."""
    from xembody.atomic import write_json_atomic

    if args.out:
        write_json_atomic(args.out, result)
    if args.json:
        print(json.dumps(result, indent=1))
    return bool(args.json)


def _validate(args) -> int:
    import torch

    from xembody.config import ConfigError
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.deploy.policy import Policy
    from xembody.train import checkpoint as ckpt
    from xembody.train.runtime import Runtime
    from xembody.train.validation import validate

    if args.samples < 1:
        raise ConfigError(f"--samples: must be >= 1, got {args.samples}")
    policy = Policy.from_pretrained(args.checkpoint)
    saved = ckpt.read_config(policy.checkpoint)
    config = _training_config(policy, args.config, "validate with", "--config")
    config.val_samples = args.samples
    mixture = Mixture(MixtureConfig.from_file(args.mixture or config.mixture_path()),
                      config.sampling_config())
    runtime = Runtime(0, 1, 0, torch.device("cpu"), None)
    metrics = validate(policy.model, mixture, config, runtime, args.batch)
    result = {"checkpoint": str(policy.checkpoint), "step": saved.get("step"),
              "samples": args.samples, "metrics": metrics}
    if _emit_json(args, result):
        return 0
    print(f"{policy.checkpoint} (step {saved.get('step')}), {args.samples} held-out samples")
    for key, value in sorted(metrics.items()):
        print(f"  {key:<40} {value:.4f}")
    return 0


def _training_config(policy, config_file: str | None, purpose: str, option: str):
    """The TrainConfig of ``config_file``, else the one saved in ``policy``'s checkpoint;
    ConfigError naming the checkpoint's config file and ``option`` when it saved none."""
    from xembody.config import ConfigError, from_dict
    from xembody.train import checkpoint as ckpt
    from xembody.train.config import TrainConfig

    if config_file:
        return TrainConfig.from_file(config_file)
    try:
        return from_dict(TrainConfig, ckpt.read_config(policy.checkpoint)["train"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{policy.checkpoint / ckpt.CONFIG_FILE}: no training config to "
                          f"{purpose} ({exc}); pass {option}") from None


def _probe_fit(args) -> int:
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.deploy.policy import Policy
    from xembody.eval.distance_fit import DistanceFitConfig, distance_fit, format_fit
    from xembody.eval.embedding import probe_sampling

    config = DistanceFitConfig(split=args.split, episodes=args.episodes,
                               per_episode=args.per_episode, offsets=tuple(args.offsets),
                               datasets=tuple(args.dataset) if args.dataset else None,
                               seed=args.seed)
    config.validate()
    policy = Policy.from_pretrained(args.checkpoint)
    mixture_file = args.mixture or _training_config(
        policy, None, "find its mixture in", "--mixture").mixture_path()
    mixture = Mixture(MixtureConfig.from_file(mixture_file), probe_sampling(policy))
    result = distance_fit(policy, mixture, config)
    result["mixture"] = str(mixture_file)
    if not _emit_json(args, result):
        print(format_fit(result))
    return 0


def _summary(args) -> int:
    from xembody.config import apply_overrides, from_dict, to_dict
    from xembody.models.config import ModelConfig, get_preset
    from xembody.models.summary import format_summary, summarize

    config = get_preset(args.preset)
    if args.overrides:
        config = from_dict(ModelConfig, apply_overrides(to_dict(config), args.overrides))
    result = summarize(config, args.preset)
    print(json.dumps(result, indent=2) if args.json else format_summary(result))
    return 0


def _embedding(args) -> int:
    from xembody.config import ConfigError
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.deploy.policy import Policy
    from xembody.eval.embedding import embedding_analysis, probe_sampling

    if args.episodes < 2 or args.per_episode < 1:
        raise ConfigError("--episodes must be >= 2 and --per-episode >= 1, got "
                          f"{args.episodes} and {args.per_episode}")
    policy = Policy.from_pretrained(args.checkpoint)
    mixture = Mixture(MixtureConfig.from_file(args.mixture), probe_sampling(policy))
    names = [ix.name for ix in mixture.indexes]
    unknown = sorted(set(args.dataset or []) - set(names))
    if unknown:
        raise ConfigError(f"--dataset {unknown[0]}: not in {args.mixture}; it has {names}")
    rows = embedding_analysis(policy, mixture, split=args.split, episodes=args.episodes,
                              per_episode=args.per_episode, seed=args.seed,
                              datasets=args.dataset)
    result = {"checkpoint": str(policy.checkpoint), "mixture": args.mixture,
              "split": args.split, "rows": rows}
    if _emit_json(args, result):
        return 0
    print(f"{'dataset':<32} {'episodes':>8} {'pairs':>6} {'steps':>9} {'R2 in-sample':>13} "
          f"{'R2 held-out':>12}")
    for r in rows:
        steps = f"{r['distance_min']:.0f}-{r['distance_max']:.0f}" if r["samples"] else "-"
        print(f"{r['dataset']:<32} {r['episodes']:>8} {r['samples']:>6} {steps:>9} "
              f"{r['r2_in_sample']:>13.3f} {r['r2_held_out']:>12.3f}")
    if any(0 < r["samples"] < 4 * r["embedding_dim"] for r in rows):
        print("in-sample R2 from fewer than 4 x D pairs (D: the embedding's size) is mostly "
              "memorization: read the held-out figure, or raise --episodes / --per-episode")
    return 0


def _probe_arguments(parser, layouts: int) -> None:
    """The arguments both simulator probes take."""
    parser.add_argument("--checkpoint", required=True, help="checkpoint directory (or run folder)")
    parser.add_argument("--scene", default="eval_hallway",
                        help="navigation scene (default eval_hallway; see `xembody sim list`)")
    parser.add_argument("--embodiment", default="locobot", help="robot that drives (its camera and speed)")
    parser.add_argument("--layouts", type=int, default=layouts,
                        help=f"layouts probed (default {layouts})")
    parser.add_argument("--layout-seed-start", type=int, default=0,
                        help="first layout seed (default 0: the evaluation map's layout; for a "
                             "training family use seeds its recordings did not)")
    parser.add_argument("--dataset", help="the checkpoint's dataset to ask in (default: the "
                                          "robot's own or the first navigation dataset)")
    parser.add_argument("--out", help="also write the result as JSON to this file")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _run_probe(args, config, probe, render) -> int:
    """Load the checkpoint, run ``probe(policy, config)``, write ``--out``, print the table
    (``render``) or ``--json``."""
    from xembody.deploy.policy import Policy

    config.validate()
    policy = Policy.from_pretrained(args.checkpoint)
    result = probe(policy, config, progress=not args.json)
    if not _emit_json(args, result):
        print(render(result))
    return 0


def _probe_distance(args) -> int:
    from xembody.eval.distance_probe import DistanceProbeConfig, format_probe, probe_distance

    config = DistanceProbeConfig(scene=args.scene, embodiment=args.embodiment,
                                 layouts=args.layouts, layout_seed_start=args.layout_seed_start,
                                 runs=args.runs, stride=args.stride, tolerance=args.tolerance,
                                 dataset=args.dataset)
    return _run_probe(args, config, probe_distance, format_probe)


def _probe_steering(args) -> int:
    from xembody.eval.steering_probe import SteeringProbeConfig, format_steering, probe_steering

    config = SteeringProbeConfig(scene=args.scene, embodiment=args.embodiment,
                                 layouts=args.layouts, layout_seed_start=args.layout_seed_start,
                                 place_stride=args.place_stride, goal_ahead=args.goal_ahead,
                                 dataset=args.dataset)
    return _run_probe(args, config, probe_steering,
                      lambda result: format_steering(result, nodes=args.by_node))
