"""The simulator's catalogue: every embodiment, task and scene with what it stands in for
(``xembody sim list`` prints it; ``--json`` prints this dict).

:func:`catalogue` returns ``{"embodiments": arms, "tasks": tabletop tasks, "mobile_robots":
mobile robots and the mobile manipulator, "scenes": navigation scenes and egg_kitchen}``, each
a dict by name, in registry order. It is read from the registries (arms, tasks, robots,
scenes), so it lists exactly what the simulator builds.
"""

from __future__ import annotations

from xembody.sim.manipulation.arms import EMBODIMENTS
from xembody.sim.manipulation.tasks import EVALUATION_TASKS, TASKS
from xembody.sim.mobile_manipulation.env import ALOHA_ARM, SCENE
from xembody.sim.navigation.robots import MOBILE_ALOHA_BASE, ROBOTS
from xembody.sim.navigation.scenes import EVALUATION_SCENES, SCENES, STANDS_IN_FOR, TRAINING_SCENES


def catalogue() -> dict[str, dict[str, dict]]:
    """Every embodiment, task and scene (module docstring), JSON-ready.

    - ``embodiments[arm]``: ``description``, ``stands_in_for``, ``control_rate_hz``,
      ``cameras`` (roles), ``spec`` (its registry spec);
    - ``tasks[task]``: ``description``, ``evaluation`` (held out), ``time_limit_s``;
    - ``mobile_robots[robot]``: ``description``, ``stands_in_for``, ``control_rate_hz``,
      ``action`` (its raw action), ``cameras``, ``scenes`` (training scenes), ``spec`` (None
      for a robot never in training data);
    - ``scenes[scene]``: ``stands_in_for``, ``use`` (``evaluation``, ``training data`` or
      ``camera checks``).
    """
    arms = {name: {"description": e.description, "stands_in_for": e.stands_in_for,
                   "control_rate_hz": e.control_rate_hz, "cameras": e.roles,
                   "spec": f"sim_{name}"} for name, e in EMBODIMENTS.items()}
    tasks = {name: {"description": cls.description, "evaluation": name in EVALUATION_TASKS,
                    "time_limit_s": cls.time_limit_s} for name, cls in TASKS.items()}
    mobile = {name: {"description": r.description, "stands_in_for": r.stands_in_for,
                     "control_rate_hz": r.control_rate_hz, "action": r.action_doc(),
                     "cameras": ["forward"], "scenes": list(r.training_scenes),
                     "spec": f"sim_{name}" if r.training_scenes else None}
              for name, r in ROBOTS.items()}
    mobile[ALOHA_ARM.name] = {"description": MOBILE_ALOHA_BASE.description,
                              "stands_in_for": MOBILE_ALOHA_BASE.stands_in_for,
                              "control_rate_hz": MOBILE_ALOHA_BASE.control_rate_hz,
                              "action": "base v m/s, w rad/s + unified 7-D arm action",
                              "cameras": ["forward", "wrist"], "scenes": [], "spec": None}
    scenes = {name: {"stands_in_for": STANDS_IN_FOR[name],
                     "use": ("evaluation" if name in EVALUATION_SCENES else
                             "training data" if name in TRAINING_SCENES else "camera checks")}
              for name in SCENES}
    scenes[SCENE] = {"stands_in_for": "the paper's Egg Nav/Pick/Place (mobile_aloha only)",
                     "use": "evaluation"}
    return {"embodiments": arms, "tasks": tasks, "mobile_robots": mobile, "scenes": scenes}
