"""Mobile robots in procedural navigation scenes.

- :mod:`.robots`: ``locobot``, ``jackal``, ``go1``, ``tello``, ``car`` (and the mobile
  manipulator's base): sizes, limits, raw action conventions, cameras, MJCF.
- :mod:`.scenes`: the scene families (GNM stand-ins, roads, the two evaluation scenes).
- :mod:`.grid`: occupancy grids, clearance, shortest paths.
- :mod:`.lens`: the drone's lens distortion.
- :mod:`.env`: ``NavigationEnv``.
- :mod:`.expert`: the pure-pursuit expert.
- :mod:`.record`: GNM and BDD100K recordings, topological maps (and their ``sim.json``).

See ``docs/sim.md``.
"""
