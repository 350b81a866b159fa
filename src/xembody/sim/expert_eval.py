"""How often the scripted experts solve their tasks (``xembody sim expert``): seeded episodes
without rendering, success counts and rates with their 95% Wilson interval.

- :func:`expert_success`: an arm on a tabletop task (success: the task's, at the end).
- :func:`mobile_expert_success`: a mobile robot in a scene (success: the goal reached without
  a collision) or the mobile manipulator in ``egg_kitchen`` (the egg on the plate without a
  collision, with per-phase counts).
"""

from __future__ import annotations

from collections.abc import Iterator

from xembody.sim.envs import make_env
from xembody.sim.manipulation.env import ManipulationEnv
from xembody.stats import wilson_interval


def _expert_runs(env, seeds: range) -> Iterator[tuple[int, list[dict]]]:
    """The env's scripted expert on each seed until it is done or the step limit: ``(seed,
    the info of every step)``; ``env.steps`` is the episode's length when it is yielded."""
    try:
        for seed in seeds:
            env.reset(seed=seed)
            expert = env.make_expert()
            infos = []
            while not expert.done and env.steps < env.max_steps:
                infos.append(env.step(expert.act())[4])
            yield seed, infos
    finally:
        env.close()


def expert_success(embodiment: str, task: str, episodes: int, *, seed_start: int = 0) -> dict:
    """Run the expert on seeds ``seed_start ..`` without rendering; success counts and rate."""
    env = ManipulationEnv(embodiment, task, cameras=(), goal_images=False,
                          terminate_on_success=False)
    successes = collisions = steps = 0
    failed_seeds = []
    for seed, infos in _expert_runs(env, range(seed_start, seed_start + episodes)):
        success = bool(infos) and infos[-1]["is_success"]
        successes += success
        collisions += any(info["collision"] for info in infos)
        steps += env.steps
        if not success:
            failed_seeds.append(seed)
    return {"embodiment": embodiment, "task": task, "episodes": episodes, "successes": successes,
            "success_rate": successes / episodes, "ci95": wilson_interval(successes, episodes),
            "mean_steps": steps / episodes, "collision_episodes": collisions,
            "failed_seeds": failed_seeds}


def mobile_expert_success(embodiment: str, scene: str, episodes: int, *,
                          seed_start: int = 0) -> dict:
    """Run the expert on seeds ``seed_start ..`` without rendering. Success: the goal reached
    without a collision (for ``mobile_aloha``: the egg on the plate, with per-phase counts)."""
    env = make_env(embodiment, scene, render=False, terminate_on_success=False)
    successes = collisions = steps = 0
    phases: dict[str, int] = {}
    failed = []
    for seed, infos in _expert_runs(env, range(seed_start, seed_start + episodes)):
        info = infos[-1] if infos else {}
        collided = info.get("collisions", 0) + info.get("arm_collisions", 0) > 0
        ok = bool(info.get("is_success")) and not collided
        successes += ok
        collisions += collided
        steps += env.steps
        for name, done in info.get("phases", {}).items():
            phases[name] = phases.get(name, 0) + bool(done)
        if not ok:
            failed.append(seed)
    row = {"embodiment": embodiment, "scene": scene, "episodes": episodes,
           "successes": successes, "success_rate": successes / episodes,
           "ci95": wilson_interval(successes, episodes), "mean_steps": steps / episodes,
           "collision_episodes": collisions, "failed_seeds": failed}
    if phases:
        row["phases"] = phases
    return row
