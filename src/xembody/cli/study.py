"""``xembody study``: run one of the paper's comparisons of data mixtures, or list them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DESCRIPTION = """\
A study is one of the paper's comparisons: a config file configs/studies/NAME.yaml naming the
datasets to record in the simulator (once, shared by every arm), the arms (mixtures of those
datasets and model settings), the training budget, and the evaluation (tasks, episodes and
seeds, the same for every arm). `xembody study NAME` records what is missing, trains each arm,
evaluates each checkpoint on held-out seeds and writes runs/studies/NAME/: results.json,
results.md (rows = arms, columns = tasks, as the paper's table), the bar plot of the paper's
figure with Wilson intervals, rollout videos, study.log and one progress line per arm.

It is resumable per arm: run it again after a kill and it continues where it stopped (a
part-trained arm from its last checkpoint); a finished arm is never trained again, and one
whose config changed is refused unless --retrain-changed (the old arm is kept aside).
--budget F scales training steps and recorded and evaluated episodes by F (results then go to
runs/studies/NAME-budgetF): --budget 0.01 checks a study in minutes. See docs/studies.md."""

EPILOG = """\
examples:
  xembody study list
  xembody study smoke                                  # two tiny arms, under a minute
  xembody study nav_helps_manip --budget 0.01          # a smoke version of a real study
  xembody study nav_helps_manip --detach               # hours, in the background
  tail -f runs/studies/nav_helps_manip/study.log"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "study", help="run one of the paper's studies (record, train each arm, evaluate, "
                      "report), or list them",
        description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("words", nargs="*", metavar="NAME | list | run NAME",
                   help="the study to run (a name under --configs, or a YAML file), or `list`")
    p.add_argument("--budget", type=float, default=1.0, metavar="F",
                   help="scale training steps and recorded and evaluated episodes by F "
                        "(minimums 10 steps, 4 recorded and 2 evaluated episodes; default 1)")
    p.add_argument("--out", type=Path,
                   help="run folder (default runs/studies/NAME, or NAME-budgetF at budget F)")
    p.add_argument("--data", type=Path,
                   help="recordings cache, shared by studies (default: _data beside the run "
                        "folder)")
    p.add_argument("--workers", type=int, help="recording and evaluation processes (default: "
                                               "the study's; results do not depend on it)")
    p.add_argument("--threads", type=int,
                   help="torch threads of the training (default: the study's; on a machine "
                        "busy with other work 1 can be many times faster than 2); not in any "
                        "fingerprint")
    p.add_argument("--retrain-changed", action="store_true",
                   help="train again the arms whose config changed since they were trained "
                        "(the old ones move to <out>/retired/, nothing is deleted)")
    p.add_argument("--detach", action="store_true",
                   help="run in the background (output appended to <out>/study.out; follow "
                        "<out>/study.log)")
    p.add_argument("--progress", action="store_true",
                   help="progress bars of recording, training and evaluation (default: on a "
                        "terminal)")
    p.add_argument("--configs", type=Path,
                   help="folder of the study configs (default configs/studies)")
    p.set_defaults(func=cmd_study, parser=p)


def cmd_study(args) -> int:
    from xembody.config import ConfigError

    words = list(args.words)
    if not words:
        args.parser.print_help()
        return 2
    if words == ["list"]:
        return _list(args)
    if words[0] == "run":
        words = words[1:]
    if len(words) != 1:
        raise ConfigError(f"study: expected one study name, `list` or `run NAME`, got {words}")
    return _run(args, words[0])


def _list(args) -> int:
    from xembody.studies.config import default_studies_dir, load_study, study_names
    from xembody.studies.run_folder import default_out
    from xembody.studies.runner import finished_arms

    folder = args.configs or default_studies_dir()
    names = study_names(folder)
    if not names:
        print(f"no studies in {folder}")
        return 0
    print(f"studies in {folder} (run one with `xembody study NAME`):")
    for name in names:
        study = load_study(name, folder).at_budget(args.budget)
        out = args.out / name if args.out else default_out(study)
        done, changed = finished_arms(study, out)
        status = (f"{len(done)}/{len(study.arms)} arms done in {out}"
                  + (f" ({len(changed)} more trained under another config)" if changed else "")
                  if out.exists() else "not run")
        print(f"\n  {name}: {study.title}\n    reproduces {study.reproduces}\n"
              f"    arms: {', '.join(a.name for a in study.arms)}\n"
              f"    tasks: {', '.join(t.key for t in study.eval.task_list())}; {status}")
        for limit in study.limitations:
            print(f"    cannot run yet: {limit}")
    return 0


def _run(args, ref: str) -> int:
    from xembody.studies.config import load_study
    from xembody.studies.run_folder import default_out, open_run_folder
    from xembody.studies.runner import Terminated, main_detached, run_study

    study = load_study(ref, args.configs).at_budget(args.budget)
    out = args.out or default_out(study)
    if args.detach:
        open_run_folder(study, out)  # refuse another study's folder before detaching
        argv = ["study", "run", ref, "--budget", repr(args.budget), "--out", str(out)]
        for flag, value in (("--data", args.data), ("--workers", args.workers),
                            ("--threads", args.threads), ("--configs", args.configs)):
            if value is not None:
                argv += [flag, str(value)]
        if args.retrain_changed:
            argv.append("--retrain-changed")
        pid = main_detached(argv, out)
        print(f"study {study.name} runs in the background (pid {pid}); follow it with\n"
              f"  tail -f {out / 'study.log'}\nits output goes to {out / 'study.out'}")
        return 0
    try:
        run_study(study, out, data_dir=args.data, retrain_changed=args.retrain_changed,
                  workers=args.workers, threads=args.threads,
                  progress=args.progress or sys.stderr.isatty())
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (Terminated): logged in study.log
        print(f"study {study.name} stopped; run the same command again to continue it "
              f"(finished arms are kept)", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    print(f"results: {out / 'results.md'}, {out / 'results.json'}")
    return 0
