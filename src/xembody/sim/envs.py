"""Which environment simulates an embodiment: the one table from a robot's name to its env.

| embodiments | environment | ``task`` |
|---|---|---|
| the arms (:data:`~xembody.sim.manipulation.arms.EMBODIMENTS`) | :class:`~xembody.sim.manipulation.env.ManipulationEnv` | a tabletop task |
| the mobile robots (:data:`~xembody.sim.navigation.robots.ROBOTS`) | :class:`~xembody.sim.navigation.env.NavigationEnv` | a scene |
| the mobile manipulator (``mobile_aloha``) | :class:`~xembody.sim.mobile_manipulation.env.MobileManipulationEnv` | ``egg_kitchen`` |

Every env takes ``(embodiment, task, **options)``. Importing this module imports MuJoCo
(:func:`xembody.sim.make_env` does not until it is called).
"""

from __future__ import annotations

from xembody.sim.manipulation.arms import EMBODIMENTS
from xembody.sim.manipulation.env import ManipulationEnv
from xembody.sim.mobile_manipulation import EMBODIMENT as MOBILE_MANIPULATOR
from xembody.sim.mobile_manipulation.env import MobileManipulationEnv
from xembody.sim.navigation.env import NavigationEnv
from xembody.sim.navigation.robots import ROBOTS

ENVIRONMENTS: dict[str, type] = {**dict.fromkeys(EMBODIMENTS, ManipulationEnv),
                                 **dict.fromkeys(ROBOTS, NavigationEnv),
                                 MOBILE_MANIPULATOR: MobileManipulationEnv}


def env_class(embodiment: str) -> type:
    """The environment class of ``embodiment`` (KeyError naming the known ones)."""
    try:
        return ENVIRONMENTS[embodiment]
    except KeyError:
        raise KeyError(f"unknown embodiment '{embodiment}'; known: "
                       f"{sorted(ENVIRONMENTS)}") from None


def make_env(embodiment: str, task: str, **options):
    """The environment of ``embodiment`` doing ``task`` (``options`` go to it)."""
    return env_class(embodiment)(embodiment, task, **options)


def mobile_env_class(embodiment: str) -> type:
    """The env that drives ``embodiment`` along a route (recording a map, following one): the
    mobile manipulator's, else :class:`NavigationEnv`, which names the known mobile robots when
    ``embodiment`` is none of them."""
    cls = ENVIRONMENTS.get(embodiment, NavigationEnv)
    return cls if issubclass(cls, NavigationEnv) else NavigationEnv
