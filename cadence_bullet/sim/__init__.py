"""PyBullet side: scene loading, cameras, distance sensor, pose sensor, kinematic drone.

Every function takes the PyBullet client id explicitly, so several scenes live in one process.
"""
