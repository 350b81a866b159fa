"""The evaluation suites: which simulated tasks mirror which of the paper's experiments.

- ``manipulation``: the paper's five WidowX tasks (two-object reaching, cluttered grasp, novel
  cluttered grasp, toy kitchen, shelf), goal image from the expert; 20 episodes each in the paper.
- ``navigation``: the LoCoBot, Jackal, Unitree Go1 and DJI Tello stand-ins in the two held-out
  scenes (the paper's "Office Hallway" and "Office Kitchen"), navigating by a recorded map.
- ``mobile_manipulation``: Egg Nav/Pick/Place on the mobile ALOHA stand-in, reported per phase.
"""

from __future__ import annotations

from dataclasses import dataclass

# Evaluation seeds start here, so they never reproduce a scene the recorder used for training
# data (recording seeds count up from 0).
EVAL_SEED_START = 100_000

MANIPULATION_TASKS = ("two_object_reach", "cluttered_grasp", "novel_cluttered_grasp",
                      "toy_kitchen", "shelf")


@dataclass(frozen=True)
class EvalTask:
    """One cell of a results table: a task on an embodiment (in a scene, for navigation)."""

    suite: str
    task: str
    embodiment: str

    @property
    def key(self) -> str:
        return f"{self.embodiment}/{self.task}"


NAVIGATION_ROBOTS = ("locobot", "jackal", "go1", "tello")
NAVIGATION_SCENES = ("eval_hallway", "eval_kitchen")
EGG_PHASES = ("navigate", "pick", "place")

SUITES: dict[str, tuple[EvalTask, ...]] = {
    "manipulation": tuple(EvalTask("manipulation", t, "widowx") for t in MANIPULATION_TASKS),
    "navigation": tuple(EvalTask("navigation", s, r) for r in NAVIGATION_ROBOTS
                        for s in NAVIGATION_SCENES),
    # one episode scores all three phases of the paper's Egg Nav/Pick/Place
    "mobile_manipulation": (EvalTask("mobile_manipulation", "egg", "mobile_aloha"),),
}


def suite_tasks(name: str) -> tuple[EvalTask, ...]:
    """The tasks of suite ``name`` (``all`` = every suite)."""
    if name == "all":
        return tuple(t for tasks in SUITES.values() for t in tasks)
    try:
        return SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite '{name}'; suites: {sorted(SUITES) + ['all']}") from None


def select_tasks(tasks: tuple[EvalTask, ...], keys: list[str] | None) -> tuple[EvalTask, ...]:
    """The tasks named by ``keys`` (``robot/task``, as in the reports), in ``keys`` order;
    all of ``tasks`` when ``keys`` is empty or None."""
    if not keys:
        return tasks
    by_key = {t.key: t for t in tasks}
    unknown = [k for k in keys if k not in by_key]
    if unknown:
        raise ValueError(f"--task: {unknown[0]!r} is not a task of this suite; tasks: {sorted(by_key)}")
    return tuple(by_key[k] for k in dict.fromkeys(keys))


def make_env(task: EvalTask, image_size: int):
    """The simulator environment of ``task``, rendering ``image_size`` px square images."""
    if task.suite == "manipulation":
        from xembody.sim.manipulation.env import ManipulationEnv

        return ManipulationEnv(task.embodiment, task.task, image_size=(image_size, image_size))
    raise ValueError(f"suite '{task.suite}' has no environment factory")
