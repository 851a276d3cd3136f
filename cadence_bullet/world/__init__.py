"""The procedural neighbourhood: layout, geometry, textures, meshes, occupancy, spec, map.

This package knows nothing of PyBullet; :mod:`cadence_bullet.sim.scene` loads what it writes.
"""
