"""A study's ``results.md`` and plots, from its ``results.json`` (one row per arm).

Per evaluated suite: the paper's table (rows = arms, columns = tasks, success with its 95%
Wilson interval, :func:`~xembody.eval.report.markdown_table`) and its figure (grouped bars
with Wilson error bars: one group per task, and for navigation one group per robot, the
paper's "Does manipulation help navigation?" figure); then the arms' training, the embedding
analysis where the study runs it, and what is pending.
"""

from __future__ import annotations

from pathlib import Path

from xembody.atomic import atomic_path
from xembody.eval.report import bar_plot, markdown_table, robot_bar_plot


def _weights(arm: dict) -> str:
    mix = ", ".join(f"{n} {w:g}" for n, w in arm["datasets"].items())
    if arm.get("balance"):
        mix += " (balance " + ", ".join(f"{g} {v:g}" for g, v in arm["balance"].items()) + ")"
    return mix


def _r2(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def write_report(results: dict, out: Path) -> dict[str, str]:
    """Write ``results.md`` and one plot per suite into ``out``; returns the plots' names."""
    arms = results["arms"]
    rows = [{"agent": a["arm"], "tasks": a["tasks"]} for a in arms]
    first, last = results["eval"]["seeds"]
    lines = [f"# {results['title']}", "",
             f"Study `{results['study']}`, reproducing {results['reproduces']}. Budget "
             f"{results['budget']:g} (training steps, recorded and evaluated episodes x "
             f"{results['budget']:g}); every arm evaluated on the same seeds {first}-{last} "
             f"({results['eval']['episodes']} episodes per task). {len(arms)} of "
             f"{len(arms) + len(results['pending'])} arms done.", ""]
    plots: dict[str, str] = {}
    suites = list(dict.fromkeys(t["suite"] for r in rows for t in r["tasks"].values()))
    for suite in suites:
        subset = [{**r, "tasks": {k: t for k, t in r["tasks"].items() if t["suite"] == suite}}
                  for r in rows]
        title = f"{results['study']}: {suite}"
        plots[suite] = bar_plot(subset, out / f"{suite}.png", title).name
        table = markdown_table(subset).replace("| agent |", "| arm |", 1)
        lines += [f"## {suite}", "", table, "", f"![{suite}]({plots[suite]})", ""]
        if suite == "navigation":
            plots["navigation_by_robot"] = robot_bar_plot(
                subset, out / "navigation_by_robot.png",
                f"{results['study']}: success per robot, both scenes").name
            lines += [f"![navigation per robot]({plots['navigation_by_robot']})", ""]
    if arms:
        lines += ["## Training", "", "| arm | recordings (weight) | preset | steps x batch | "
                  "training min | evaluation min | finished |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {a['arm']} | {_weights(a)} | {a['preset']} | {a['steps']} x "
                  f"{a['batch_size']} | {a['train_minutes']:.1f}"
                  + (f" (study {a['trained_in']})" if a.get("trained_in") else "")
                  + f" | {a['eval_minutes']:.1f} | "
                  f"{a['finished']} |" for a in arms]
        lines.append("")
    probed = [a for a in arms if a.get("embedding")]
    if probed:
        lines += ["## Embedding analysis", "",
                  "The linear fit of the steps-to-goal from the embedding the heads read "
                  "(`xembody model embedding`): R^2 in-sample is the paper's figure, held-out "
                  "fits on half the episodes and scores the other half.", "",
                  "| arm | dataset | episodes | pairs | R^2 in-sample | R^2 held-out |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {a['arm']} | {r['dataset']} | {r['episodes']} | {r['samples']} | "
                  f"{_r2(r['r2_in_sample'])} | {_r2(r['r2_held_out'])} |"
                  for a in probed for r in a["embedding"]]
        lines.append("")
    videos = [(a["arm"], v) for a in arms for t in a["tasks"].values() for v in t["videos"]]
    if videos:
        lines += ["Rollout videos: " + ", ".join(f"[{arm}: {Path(v).stem}]({v})"
                                                 for arm, v in videos), ""]
    if results["pending"]:
        lines += ["Not run yet: " + ", ".join(results["pending"]) + ".", ""]
    if results["limitations"]:
        lines += ["## What this project cannot run of the paper's study yet", ""]
        lines += [f"- {x}" for x in results["limitations"]] + [""]
    budget = "" if results["budget"] == 1 else f" --budget {results['budget']:g}"
    lines.append(f"Every number above is in `results.json`, written by `xembody study "
                 f"{results['study']}{budget}`.")
    with atomic_path(out / "results.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return plots
