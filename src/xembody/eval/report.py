"""Evaluation reports: ``results.json``, a markdown table shaped like the paper's, bar plots.

Rows are agents (checkpoints, or the expert and random references), columns are tasks, as in
the paper's "Manipulation Evaluations" table; navigation cells also carry collisions per run,
as in its "Navigation Evaluations" table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xembody.atomic import atomic_path, write_json_atomic
from xembody.stats import wilson_interval


def markdown_table(results: list[dict]) -> str:
    """One row per agent, one column per task: success % [95% CI] (and collisions for navigation)."""
    keys = list(dict.fromkeys(k for r in results for k in r["tasks"]))
    header = "| agent | " + " | ".join(keys) + " | mean |"
    lines = [header, "|" + "---|" * (len(keys) + 2)]
    for r in results:
        cells, rates = [], []
        for key in keys:
            t = r["tasks"].get(key)
            if t is None:
                cells.append("-")
                continue
            rates.append(t["success_rate"])
            low, high = t["ci95"]
            cell = f"{100 * t['success_rate']:.0f}% [{100 * low:.0f}-{100 * high:.0f}]"
            if t["suite"] != "manipulation" or t["collisions_per_episode"] > 0:
                cell += f", coll. {t['collisions_per_episode']:.2f}"
            if "route_progress" in t:
                cell += f", route {100 * t['route_progress']:.0f}%"
            if "localized_share" in t:
                cell += f", loc. {100 * t['localized_share']:.0f}%"
            cells.append(cell)
        mean = f"{100 * sum(rates) / len(rates):.0f}%" if rates else "-"
        lines.append(f"| {r['agent']} | " + " | ".join(cells) + f" | {mean} |")
    cells_shown = [t for r in results for t in r["tasks"].values()]
    episodes = {t["episodes"] for t in cells_shown}
    # The legend names only what the cells show: a manipulation table has no route or map.
    legend = [f"Success rate over {'/'.join(map(str, sorted(episodes)))} seeded episodes per "
              "cell, with its 95% Wilson interval"]
    if any(t["suite"] != "manipulation" or t["collisions_per_episode"] > 0 for t in cells_shown):
        legend.append("coll. = collision events per episode")
    if any("route_progress" in t for t in cells_shown):
        legend.append("route = mean share of the map's route driven (the furthest node passed "
                      "within 0.5 m)")
    if any("localized_share" in t for t in cells_shown):
        legend.append("loc. = share of the navigator's steps localized within 8 map nodes (2 s "
                      "of route) of the robot, whether or not the run succeeds")
    lines += ["", "; ".join(legend) + "."]
    return "\n".join(lines)


def grouped_bars(groups: list[str], series: list[tuple[str, list[float], list[tuple]]],
                 out: Path, title: str, *, fontsize: int = 7) -> Path:
    """Save a grouped bar plot of success rates: ``series`` is ``(label, rates [G] in 0..1,
    (low, high) [G] 95% intervals)`` per bar colour, ``groups`` the G x-axis labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    width = 0.8 / max(1, len(series))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(groups) + 1.5), 3.4))
    x = np.arange(len(groups))
    for i, (label, rates, intervals) in enumerate(series):
        rates = np.asarray(rates, dtype=float)
        lows, highs = (np.asarray(v, dtype=float) for v in zip(*intervals)) if intervals else ([], [])
        err = np.clip(np.stack([rates - lows, highs - rates]), 0, None) * 100  # rounding at 0%/100%
        ax.bar(x + (i - (len(series) - 1) / 2) * width, rates * 100, width, yerr=err, capsize=2,
               label=label)
    ax.set_xticks(x, groups, fontsize=fontsize)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return out


def bar_plot(results: list[dict], out: Path, title: str) -> Path:
    """Grouped bars: success rate per task, one colour per agent, 95% intervals as error bars."""
    nan = float("nan")
    keys = list(dict.fromkeys(k for r in results for k in r["tasks"]))
    series = [(r["agent"], [r["tasks"].get(k, {}).get("success_rate", nan) for k in keys],
               [tuple(r["tasks"].get(k, {}).get("ci95", [nan, nan])) for k in keys])
              for r in results]
    return grouped_bars([k.split("/", 1)[-1].replace("_", "\n") for k in keys], series, out,
                        title)


def robot_bar_plot(results: list[dict], out: Path, title: str) -> Path:
    """The paper's navigation figure ("Does manipulation help navigation?"): one group of bars
    per robot, one bar per agent, the success rate pooled over the robot's scenes with the 95%
    Wilson interval of the pooled episodes."""
    robots = list(dict.fromkeys(t["embodiment"] for r in results for t in r["tasks"].values()))
    series = []
    for r in results:
        rates, intervals = [], []
        for robot in robots:
            cells = [t for t in r["tasks"].values() if t["embodiment"] == robot]
            wins, n = sum(t["successes"] for t in cells), sum(t["episodes"] for t in cells)
            rates.append(wins / n if n else float("nan"))
            intervals.append(wilson_interval(wins, n) if n else (float("nan"), float("nan")))
        series.append((r["agent"], rates, intervals))
    return grouped_bars(robots, series, out, title, fontsize=8)


def write_report(results: list[dict], out: Path, title: str = "closed-loop evaluation") -> dict:
    """Write results.json, results.md and one bar plot per suite into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", {"title": title, "results": results})
    suites = list(dict.fromkeys(t["suite"] for r in results for t in r["tasks"].values()))
    sections, plots = [f"# {title}", ""], {}
    for suite in suites:
        subset = [{**r, "tasks": {k: t for k, t in r["tasks"].items() if t["suite"] == suite}}
                  for r in results]
        plot = bar_plot(subset, out / f"{suite}.png", f"{title}: {suite}")
        plots[suite] = plot.name
        sections += [f"## {suite}", "", markdown_table(subset), "", f"![{suite}]({plot.name})", ""]
        if suite == "navigation":
            by_robot = robot_bar_plot(subset, out / "navigation_by_robot.png",
                                      f"{title}: success per robot, both scenes")
            plots["navigation_by_robot"] = by_robot.name
            sections += [f"![navigation per robot]({by_robot.name})", ""]
        videos = [v for r in subset for t in r["tasks"].values() for v in t["videos"]]
        if videos:
            sections += ["Rollout videos: " + ", ".join(
                f"[{Path(v).name}]({Path(v).relative_to(out) if Path(v).is_relative_to(out) else v})"
                for v in videos), ""]
    with atomic_path(out / "results.md") as tmp:
        tmp.write_text("\n".join(sections))
    return {"results": str(out / "results.json"), "table": str(out / "results.md"), "plots": plots}
