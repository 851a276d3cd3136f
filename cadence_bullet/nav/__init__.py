"""Navigation and adaptation: the gymnasium env over a perception backend (``env``, ``backends``:
cache or live PyBullet), the double DQN with DQfD (``dqn``), the A* warm start (``demos``),
callbacks (curriculum, validation), the trainer (``train``), self-describing run folders (``run``)
and evaluation with the random and greedy baselines (``evaluate``)."""
