"""Navigation and adaptation: the gymnasium env (and, next, the double DQN and its trainer)."""
