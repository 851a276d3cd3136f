"""Which code wrote a file: the git commit of the package's checkout (run folders, results, benchmark
records carry it)."""

from __future__ import annotations

import subprocess
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def git_commit() -> dict:
    """``{"commit", "dirty"}``: the commit the package's checkout is at and whether its tracked files
    differ from it; nulls outside a git checkout (an installed wheel)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=PACKAGE).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no") != ""
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}
    return {"commit": head, "dirty": dirty}
