"""The simulated world: MuJoCo robots, tasks and scripted experts that write real datasets.

- :mod:`xembody.sim.engine`: the generic layer (MJCF builder, off-screen rendering, the
  gymnasium base env, seeding, snapshots, domain randomization), shared by every robot family.
- :mod:`xembody.sim.manipulation`: arms at a table (``widowx`` and three stand-ins for Open
  X-Embodiment datasets), objects, fixtures, the paper's five evaluation tasks and a
  pick-and-place task, scripted experts.
- :mod:`xembody.sim.navigation`: mobile robots (``locobot``, ``jackal``, ``go1``, ``tello``,
  ``car``), procedural scenes standing in for the GNM sub-datasets and BDD100K, the two
  evaluation scenes, occupancy grids, planners, pure-pursuit experts, GNM / BDD100K recording
  and topological maps.
- :mod:`xembody.sim.mobile_manipulation`: ``mobile_aloha`` and the Egg Nav/Pick/Place task.
- :mod:`xembody.sim.envs`: which environment simulates each embodiment.
- :mod:`xembody.sim.catalogue`: every embodiment, task and scene (``xembody sim list``).
- :mod:`xembody.sim.record`: expert episodes -> RLDS datasets (``xembody sim record``).
- :mod:`xembody.sim.frame_check`: checks a registry spec's axis mapping in the images.
- :mod:`xembody.sim.gallery`: pictures and videos of everything (``xembody sim gallery``).
- :mod:`xembody.sim.expert_eval`: how often the scripted experts succeed (``xembody sim expert``).

The simulator imports nothing of the deploy runtime, the evaluation, training or the command
line (a test walks the imports): the robots behind the runtime's ``Robot`` interface and the
privileged reference policies are the evaluation's (:mod:`xembody.eval.sim_robots`,
:mod:`xembody.eval.oracles`). See ``docs/sim.md``. Importing this package does not import
MuJoCo.
"""

from __future__ import annotations


def make_env(embodiment: str = "widowx", task: str = "cluttered_grasp", **kwargs):
    """The environment of ``embodiment`` doing ``task`` (keyword arguments go to it):

    - an arm and a tabletop task: :class:`~xembody.sim.manipulation.env.ManipulationEnv`;
    - a mobile robot and a scene: :class:`~xembody.sim.navigation.env.NavigationEnv`;
    - ``mobile_aloha`` and ``egg_kitchen``:
      :class:`~xembody.sim.mobile_manipulation.env.MobileManipulationEnv`.
    """
    from xembody.sim.envs import make_env as make  # imports MuJoCo

    return make(embodiment, task, **kwargs)
