"""Plumbing shared by the ``taskfn`` commands: option definitions, JSON output, parsing of lists.

Not a command module (its name does not start with ``cmd_``, so
:mod:`toolkit.cli` does not register it). Everything here is presentation:
no validation that the library does itself (a callback such as :func:`finite` only
names the option in a usage error for a value the library refuses too).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import typer

from toolkit.errors import InputError
from toolkit.io import check_output_file, write_text_atomic
from toolkit.paper.positivity import DEFAULT_MARGIN

# ---------------------------------------------------------------------------
# option definitions used by several commands (typer reads them as defaults)
# ---------------------------------------------------------------------------

#: the optional system file of most commands
SYSTEM_ARG = typer.Argument(None, help="System TOML file (default: the shipped paper set-up).")
#: ``--of NAME`` (repeatable): the subsystem or combination a command looks at (one name in every command)
OUTPUTS_OPT = typer.Option(None, "--of", help="Subsystem or combination (repeatable; default: all).")
#: ``--json``: always a flag that prints JSON to stdout
JSON_OPT = typer.Option(False, "--json", help="Print the result as JSON.")
#: ``-o/--output PATH``: always the path written (``--json-file``: the former spelling, kept for one release)
JSON_FILE_OPT = typer.Option(None, "-o", "--output", "--json-file", help="Also write the JSON to this file.")


def check_output_path(path: Path | None, names=()) -> None:
    """Refuse an output path before any work is done.

    ``-o/--output NAME`` where NAME is a subsystem or combination is the former meaning of ``--output``
    (the user meant ``--of NAME``); a directory, or a path under a file, cannot be written as a file.
    ``None`` (the option not given) passes.

    Raises
    ------
    InputError
        ``path`` has no suffix and is one of ``names``; or it cannot be a file (``PATH: is a directory,
        expected a file``).
    """
    if not isinstance(path, (str, Path)):   # None, or typer's default when the command is called as a function
        return
    if not Path(path).suffix and str(path) in set(names):
        raise InputError(f"--output {path}: --output is the file written; choose the matrix with --of {path}")
    check_output_file(path)


def finite(value: float | None) -> float | None:
    """Callback of a float option: a usage error naming the option for NaN or ±inf (click's ``min=``/``max=``
    let NaN through); None (not given) passes."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"must be a finite number, got {value!r}")
    return value


#: ``--margin``: the positivity rule's margin (a condition holds where ``value ≥ margin``, units of ``M``)
MARGIN_OPT = typer.Option(DEFAULT_MARGIN, "--margin", callback=finite,   # the library: check_margin
                          help="A condition holds where value ≥ margin (units of M, finite).")


def emit_json(result: dict, json_out: bool, path: Path | None, default: Any = float) -> bool:
    """Write ``result`` as indented JSON to ``path`` (atomically) and/or print it.

    Parameters
    ----------
    result : dict
        JSON-serialisable result of a command.
    json_out : bool
        Print the JSON on stdout (``--json``).
    path : Path, optional
        Also write the JSON, with a final newline, to this file.
    default : callable, optional
        ``json.dumps`` fallback for non-JSON values (numpy scalars → ``float``).

    Returns
    -------
    bool
        ``json_out``: True when the command is done (no table to print).
    """
    text = json.dumps(result, indent=2, default=default)
    if path is not None:
        write_text_atomic(path, text + "\n")
    if json_out:
        print(text)
    return json_out


def console(stderr: bool = False):
    """A :class:`rich.console.Console` (imported lazily: ``taskfn --help`` stays fast)."""
    from rich.console import Console

    return Console(stderr=stderr)


def fmt(x) -> str:
    """A table cell: ``—`` for None, 4 significant digits for floats."""
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def sig3(x) -> str:
    """Three significant digits without an exponent from 10⁻³ to 10⁶: ``0.0257``, ``79.2``, ``3080``;
    ``2.44e7`` outside (``—`` for None). For the 80-column tables: never ``3.08e+03``."""
    if x is None:
        return "—"
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")) or x == 0:
        return f"{x:g}"
    if 1e-3 <= abs(x) < 1e6:
        v = float(f"{x:.3g}")
        return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"
    m, e = f"{x:.2e}".split("e")
    return f"{float(m):g}e{int(e)}"


def si(x, unit: str = "") -> str:
    """Three significant digits with an SI prefix: ``794 points/s``, ``27.8 k points/s``, ``2.44 M points/s``."""
    if x is None:
        return "—"
    x = float(x)
    for scale, prefix in ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale * 0.9995:
            return f"{sig3(x / scale)} {prefix}" + (f" {unit}" if unit else "")
    return sig3(x) + (f" {unit}" if unit else "")


def fits(renderable, width: int) -> bool:
    """True when ``renderable`` renders within ``width`` columns with no cell cut short (no ``…``)."""
    import io

    from rich.console import Console

    con = Console(file=io.StringIO(), width=width, color_system=None, force_terminal=False)
    con.print(renderable)
    text = con.file.getvalue()
    return "…" not in text and all(len(line.rstrip()) <= width for line in text.splitlines())


def split_list(s: str | None) -> list[str]:
    """``"a, b,,c"`` → ``["a", "b", "c"]`` (None or empty → ``[]``)."""
    return [x.strip() for x in (s or "").split(",") if x.strip()]


def key_values(items: list[str] | None, what: str) -> dict[str, float]:
    """Parse repeatable ``key=value[,key=value]`` options into ``{key: float}``.

    Parameters
    ----------
    items : list of str, optional
        The option's values as typed.
    what : str
        The option's name for error messages (``--fix``, ``--at``).

    Raises
    ------
    InputError
        A part without ``=`` or a value that is not a number.
    """
    out = {}
    for it in items or []:
        for part in split_list(it):
            if "=" not in part:
                raise InputError(f"{what}: expected key=value, got {part!r}")
            k, v = part.split("=", 1)
            try:
                out[k.strip()] = float(v)
            except ValueError:
                raise InputError(f"{what}: {k.strip()}: not a number: {v!r}") from None
    return out


#: keys of an approach envelope (``--envelope LATERAL,HEIGHT,TILT``) in the order of the flag
ENVELOPE_KEYS = ("lateral_mm", "height_mm", "tilt_deg")


def parse_envelope(text: str) -> dict[str, float]:
    """``--envelope LATERAL,HEIGHT,TILT`` [mm, mm, deg] → ``{lateral_mm, height_mm, tilt_deg}``.

    Raises
    ------
    InputError
        Not three finite numbers ≥ 0.
    """
    import math

    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise InputError(f"--envelope must be LATERAL_MM,HEIGHT_MM,TILT_DEG (three numbers ≥ 0), got {text!r}")
    return dict(zip(ENVELOPE_KEYS, vals))
