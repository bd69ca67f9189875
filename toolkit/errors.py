"""Exception family of taskfn.

Every error taskfn reports to a user derives from :class:`TaskfnError` (a
``ValueError``), so the command line prints it on one line without a
traceback and exits with code 2 (invalid input) — or, for the failures of
a computation, with the code the command documents. Raise the most specific
class that applies:

=====================  ==========================================================
class                  raised when
=====================  ==========================================================
:class:`ConfigError`   a system or design file (or an in-memory document) is
                       invalid: names the file, the key path and the expectation
:class:`InputError`    an argument of a library call or a command is invalid
                       (unknown output name, bad range, wrong shape)
:class:`NumericsError` a computation cannot give a trustworthy number
                       (non-finite values, a singular model, no bracket)
:class:`SolverError`   an optimisation solver (cvxpy, IPOPT) failed
:class:`CodegenError`  generating or compiling C failed (callers fall back)
:class:`SimulationError` the DART simulation cannot run a scenario as asked
=====================  ==========================================================

Examples
--------
>>> from toolkit.errors import ConfigError, TaskfnError
>>> err = ConfigError("sys.toml", "control.gain", "must be > 0, got -1")
>>> str(err)
'sys.toml: control.gain: must be > 0, got -1'
>>> isinstance(err, TaskfnError) and isinstance(err, ValueError)
True
"""

from __future__ import annotations

__all__ = [
    "CodegenError",
    "ConfigError",
    "InputError",
    "NumericsError",
    "SimulationError",
    "SolverError",
    "TaskfnError",
]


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


class InputError(TaskfnError):
    """An argument of a library call or a command is invalid."""


class NumericsError(TaskfnError):
    """A computation cannot produce a trustworthy number."""


class SolverError(TaskfnError):
    """An optimisation solver failed (the message names the solver and the problem)."""


class CodegenError(TaskfnError):
    """Generating or compiling the C back end failed; callers fall back to CasADi."""


class SimulationError(TaskfnError):
    """The simulation cannot run a scenario as asked."""
