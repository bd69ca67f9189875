"""Exception family of taskfn.

All user-facing errors derive from :class:`TaskfnError` (a ``ValueError``),
so the command line can print them on one line without a traceback.
"""

from __future__ import annotations


class TaskfnError(ValueError):
    """Base class of every error taskfn reports to a user."""


class ConfigError(TaskfnError):
    """A system or design file is invalid.

    Parameters
    ----------
    file : str or None
        Path of the file (``None`` for in-memory data).
    key : str
        Dotted key path inside the file, e.g. ``cameras.left.target.points[3]``.
    message : str
        What was expected and what was found.
    """

    def __init__(self, file: str | None, key: str, message: str):
        self.file = file
        self.key = key
        self.message = message
        where = f"{file}: " if file else ""
        keypart = f"{key}: " if key else ""
        super().__init__(f"{where}{keypart}{message}")


class ShapeError(TaskfnError):
    """An array argument has the wrong shape."""


class DesignError(TaskfnError):
    """A design does not satisfy a condition it claims to satisfy."""
