"""PyBullet, imported without its "pybullet build time" banner (noise in every script's output).
Import ``pybullet`` from here inside the package."""

from __future__ import annotations

import ctypes
import os
import sys


def _import_quietly():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    try:
        import pybullet

        ctypes.CDLL(None).fflush(None)  # the banner may sit in a C stdio buffer: drop it while muted
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
    return pybullet


pybullet = _import_quietly()
