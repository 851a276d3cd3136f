"""Domain errors. The CLI turns any :class:`CadenceError` into one line on stderr and exit code 2."""


class CadenceError(Exception):
    """Base class for errors caused by bad input (files, configs, poses), not by bugs."""


class ConfigError(CadenceError):
    """An unknown preset, an unknown or mistyped override key, or an out-of-range value."""


class WorldSpecError(CadenceError):
    """A world folder whose world.json or files are missing, malformed or inconsistent."""


class PoseError(CadenceError):
    """A drone pose inside an obstacle or outside the map bounds."""


class RendererError(CadenceError):
    """A renderer that cannot be loaded on this machine (for example EGL without a GPU)."""


class DatasetError(CadenceError):
    """A dataset folder whose manifest or shards are missing, malformed or inconsistent."""


class OutputError(CadenceError):
    """An output folder a stage may not write: it holds foreign files, is a file, or is in use."""
