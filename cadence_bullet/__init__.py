"""cadence-bullet: an offline PyBullet testbed for CADENCE (context-adaptive depth estimation).

Stages (each a module, each a script in ``scripts/``):
    world  -> procedural neighbourhood (``cadence_bullet.world``)
    sim    -> PyBullet scene, cameras, range sensor, kinematic drone (``cadence_bullet.sim``)
    data   -> RGB-D collection and its torch Dataset (``cadence_bullet.data``)
"""

__version__ = "0.1.0"
