"""Navigation and adaptation: the gymnasium env over a perception backend (``env``, ``backends``:
cache or live PyBullet), the map a flight perceives (``perceived_map``) and the route on it
(``map_planner``), the baselines (``baselines``), the double DQN (``dqn``, ``replay``) with DQfD
(``dqfd``), the algorithm switch (``algorithms``), the warm start from expert demonstrations and
DAgger (``warm_start``), callbacks (curriculum, validation), the trainer (``train``), its saved
models and resume point (``checkpoints``), self-describing run folders (``run``) and evaluation
(``evaluate``)."""
