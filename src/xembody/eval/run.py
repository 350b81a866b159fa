"""Run seeded closed-loop episodes of a suite, in worker processes, and aggregate them.

Evaluation seeds start at ``EVAL_SEED_START`` so they never reproduce a scene the recorder
used for training data (recording seeds count up from 0).
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from xembody.atomic import write_bytes_atomic
from xembody.data.formats.video import write_video
from xembody.eval.agents import AgentSpec, build_agent
from xembody.eval.suites import EGG_PHASES, EVAL_SEED_START, EvalTask, make_env
from xembody.stats import wilson_interval


def _tile(images: list[np.ndarray]) -> np.ndarray:
    """Images side by side (padded to the tallest), for rollout videos."""
    height = max(i.shape[0] for i in images)
    padded = [np.pad(i, ((0, height - i.shape[0]), (0, 0), (0, 0))) for i in images]
    return np.concatenate(padded, axis=1)


def run_episode(env, agent, seed: int, *, record: bool = False) -> dict:
    """One episode: success (at any step), collision events (rising edges), steps, frames."""
    obs, info = env.reset(seed=seed)
    agent.reset(env, obs, info, seed)
    goal = info.get("goal_images", {})
    cameras = [k for k, v in obs.items() if isinstance(v, np.ndarray) and v.ndim == 3]
    frames = []
    success, collisions, touching, steps = False, 0, False, 0
    while True:
        if record:
            frames.append(_tile([obs[c] for c in cameras] + [goal[c] for c in cameras if c in goal]))
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        steps += 1
        collisions += int(info["collision"] and not touching)
        touching = bool(info["collision"])
        success = success or bool(info["is_success"])
        if terminated or truncated:
            break
    if record:
        frames.append(_tile([obs[c] for c in cameras] + [goal[c] for c in cameras if c in goal]))
    return {"seed": seed, "success": success, "collisions": collisions, "steps": steps,
            "frames": frames}


_CACHE: dict = {}


def _manipulation_episode(task: EvalTask, spec: AgentSpec, seed: int, image_size: int,
                          record: bool) -> dict:
    key = (task, spec, image_size)
    if key not in _CACHE:  # one env and agent per task in each worker
        _CACHE[key] = (make_env(task, image_size), build_agent(spec, task.embodiment))
    env, agent = _CACHE[key]
    result = run_episode(env, agent, seed, record=record)
    result["fps"] = env.control_rate_hz
    return result


def _episode_job(job: tuple) -> dict:
    task, spec, seed, image_size, video_dir, maps_dir, trace_dir = job
    record = video_dir is not None
    if task.suite == "manipulation":
        result = _manipulation_episode(task, spec, seed, image_size, record)
    elif task.suite == "navigation":
        from xembody.eval.mobile import navigation_episode

        result = navigation_episode(task.embodiment, task.task, spec, seed, image_size,
                                    Path(maps_dir), record)
    else:
        from xembody.eval.mobile import egg_episode

        result = egg_episode(spec, seed, image_size, Path(maps_dir), record)
    frames = result.pop("frames")
    fps = result.pop("fps")
    trace = result.pop("trace", None)
    if trace is not None and trace_dir is not None:
        path = Path(trace_dir) / f"{task.embodiment}_{task.task}_seed{seed}.jsonl"
        lines = "".join(json.dumps(row) + "\n" for row in trace)
        result["trace"] = str(write_bytes_atomic(path, lines.encode()))
    if record and frames:
        path = Path(video_dir) / f"{task.embodiment}_{task.task}_seed{seed}.mp4"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_video(path, frames, fps=fps)
        result["video"] = str(path)
    result["task"] = task.key
    result["seed"] = seed
    return result


def _init_worker() -> None:

    torch.set_num_threads(1)  # one process per core is faster than threads fighting over them


def evaluate(tasks: tuple[EvalTask, ...], agent: AgentSpec, episodes: int, *, workers: int = 1,
             seed_start: int = EVAL_SEED_START, image_size: int = 64, videos: int = 0,
             out: Path | None = None, maps_dir: Path | None = None, progress: bool = True) -> dict:
    """Run ``episodes`` seeded episodes of every task with ``agent``; returns the results dict.

    ``videos`` episodes per task are recorded to ``<out>/videos/`` (mp4). Every navigation
    episode writes its per-step navigator decisions to
    ``<out>/traces/<agent kind>[+oracle_<part>]/<robot>_<scene>_seed<k>.jsonl``, one folder per agent kind, so
    that the references evaluated into the same folder (as the demo does) keep the policy's
    (see :func:`~xembody.eval.mobile.navigation_trace`). Navigation maps are recorded once into
    ``maps_dir`` (default ``<out>/maps``) and reused.
    """
    if maps_dir is None:
        maps_dir = (out or Path(".")) / "maps"
    if any(t.suite != "manipulation" for t in tasks):
        _record_maps(tasks, image_size, Path(maps_dir))  # once, before the workers need them
    jobs = []
    for task in tasks:
        for i in range(episodes):
            video_dir = str(out / "videos") if (out is not None and i < videos) else None
            trace_dir = str(out / "traces" / agent.trace_name) if out is not None else None
            jobs.append((task, agent, seed_start + i, image_size, video_dir, str(maps_dir),
                         trace_dir))
    bar = None
    if progress:
        bar = tqdm(total=len(jobs), desc=f"eval {agent.trace_name}", unit="episode", dynamic_ncols=True)
    results = []
    if workers <= 1:
        _init_worker()
        for job in jobs:
            results.append(_episode_job(job))
            if bar is not None:
                bar.update(1)
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker) as pool:
            for r in pool.imap_unordered(_episode_job, jobs):
                results.append(r)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    return aggregate(tasks, agent, results)


def _record_maps(tasks: tuple[EvalTask, ...], image_size: int, maps_dir: Path) -> None:
    from xembody.eval.mobile import EGG_SCENE, map_for

    for task in tasks:
        if task.suite == "navigation":
            map_for(task.embodiment, task.task, image_size, maps_dir)
        elif task.suite == "mobile_manipulation":
            map_for(task.embodiment, EGG_SCENE, image_size, maps_dir)


def _phase_rows(tasks: tuple[EvalTask, ...], episodes: list[dict]):
    """Egg episodes score one row per phase (``mobile_aloha/egg_pick``...), like the paper."""
    rows, cells = [], []
    for task in tasks:
        if task.suite != "mobile_manipulation":
            cells.append(task)
            continue
        for phase in EGG_PHASES:
            cell = EvalTask(task.suite, f"{task.task}_{phase}", task.embodiment)
            cells.append(cell)
            rows += [{**e, "task": cell.key, "success": e["phases"].get(phase, False)}
                     for e in episodes if e["task"] == task.key]
    return tuple(cells), [e for e in episodes if "phases" not in e] + rows


def aggregate(tasks: tuple[EvalTask, ...], agent: AgentSpec, episodes: list[dict]) -> dict:
    """Per task: success rate with its 95% Wilson interval, collisions and steps per episode,
    and for navigation the mean route progress (:func:`~xembody.eval.mobile.route_progress`)
    and the mean share of steps localized (:func:`~xembody.eval.mobile.localized_share`)."""
    tasks, episodes = _phase_rows(tasks, episodes)
    by_task = defaultdict(list)
    for e in episodes:
        by_task[e["task"]].append(e)
    summary = {}
    for task in tasks:
        rows = sorted(by_task[task.key], key=lambda r: r["seed"])
        n = len(rows)
        wins = sum(r["success"] for r in rows)
        low, high = wilson_interval(wins, n)
        summary[task.key] = {
            "suite": task.suite, "task": task.task, "embodiment": task.embodiment,
            "episodes": n, "successes": wins, "success_rate": wins / n if n else 0.0,
            "ci95": [low, high],
            "collisions_per_episode": float(np.mean([r["collisions"] for r in rows])) if n else 0.0,
            "steps_per_episode": float(np.mean([r["steps"] for r in rows])) if n else 0.0,
            **({"route_progress": float(np.mean([r["progress"] for r in rows]))}
               if n and all("progress" in r for r in rows) else {}),
            **({"localized_share": float(np.nanmean([r["localized"] for r in rows]))}
               if n and all("localized" in r for r in rows) else {}),
            "failed_seeds": [r["seed"] for r in rows if not r["success"]],
            "videos": [r["video"] for r in rows if "video" in r],
        }
    # every setting of the agent (node spacing, waypoint spacing...), so a row can be rerun
    return {"agent": agent.label, "agent_spec": dataclasses.asdict(agent), "tasks": summary}
