"""Offline data: RGB-D collection and its torch Dataset (later: observation cache, A* paths)."""
