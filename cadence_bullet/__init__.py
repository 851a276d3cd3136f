"""cadence-bullet: an offline PyBullet testbed for CADENCE (context-adaptive depth estimation).

Stages (each a module, each a script in ``scripts/``):
    world  -> procedural neighbourhood (``cadence_bullet.world``)
    sim    -> PyBullet scene, cameras, range sensor, kinematic drone (``cadence_bullet.sim``)
    data   -> RGB-D collection, observation cache, A* episode sets, curriculum (``cadence_bullet.data``)
    perception -> the slimmable depth network (``cadence_bullet.perception``)
    energy -> energy profiles and the local benchmark (``cadence_bullet.energy``)
    nav    -> the navigation-and-adaptation env and double DQN (``cadence_bullet.nav``)
    analysis -> tables, figures and the paper's claims from run folders (``cadence_bullet.analysis``)
    experiment -> the paper's whole study, every stage, locally or on Ray (``cadence_bullet.experiment``)
Beside them: ``bench`` (``python -m cadence_bullet.bench``: speed and reproducibility against a
baseline in the same process), ``outputs`` (what each stage's folder may hold, its lock).

Importing the package registers the gymnasium env ``cadence_bullet/CadenceNav-v0``.
"""

__version__ = "0.1.0"


def _register_envs() -> None:
    try:
        import gymnasium
    except ImportError:  # the env needs gymnasium; the other stages do not
        return
    if "cadence_bullet/CadenceNav-v0" not in gymnasium.registry:
        gymnasium.register("cadence_bullet/CadenceNav-v0", entry_point="cadence_bullet.nav.env:CadenceNavEnv")


_register_envs()
