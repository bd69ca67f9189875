"""Command-line interface of taskfn (thin: parse, call the library, print).

Each command group lives in its own module ``toolkit/cli/cmd_*.py``: the
commands are module-level functions (importable and testable, e.g.
``from toolkit.cli.cmd_robust import worst_case``) and ``register(app)``
adds them; this package discovers the modules, so features can add commands
without touching each other's files. Shared option definitions and the JSON
output live in :mod:`toolkit.cli._common`. Validation is the library's: its
errors (:class:`toolkit.errors.TaskfnError` and subclasses) become one-line
messages with exit code 2 in :func:`main`.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import typer

from toolkit.errors import TaskfnError

app = typer.Typer(
    name="taskfn",
    help="Design and verify multi-sensor task-function robot controllers "
    "(Malis, Morel & Chaumette).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain help: units in brackets ("[mm]") stay visible, flags show no "<bool>" metavar
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _print_version(value: bool) -> None:
    if value:
        from toolkit import __version__

        print(f"taskfn {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """taskfn: stability reports, sweeps, robustness, tuning, simulation and design documents."""


#: the command modules in the order of the workflow (``taskfn --help`` lists their commands so); others after
WORKFLOW = ("cmd_report", "cmd_robust", "cmd_sweep", "cmd_tune", "cmd_contact", "cmd_simulate", "cmd_document")


def _register_commands() -> None:
    pkg = sys.modules[__name__]
    order = {m: i for i, m in enumerate(WORKFLOW)}
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: (order.get(m.name, len(order)), m.name)):
        if info.name.startswith("cmd_"):
            mod = importlib.import_module(f"{__name__}.{info.name}")
            mod.register(app)
    for ci in app.registered_commands:      # the whole first paragraph in `taskfn -h` (click would cut at "eq. ")
        doc = (ci.callback.__doc__ or "").strip() if ci.callback else ""
        if ci.short_help is None and doc:
            ci.short_help = " ".join(doc.split("\n\n")[0].split())


_register_commands()


def _os_error_text(exc: OSError) -> str:
    """One line for a path the operating system refused: ``PATH: is a directory, expected a file``."""
    what = {IsADirectoryError: "is a directory, expected a file", NotADirectoryError: "not a directory",
            PermissionError: "permission denied"}.get(type(exc), (exc.strerror or str(exc)).lower())
    path = exc.filename if exc.filename is not None else ""
    return f"{path}: {what}" if path != "" else what


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``taskfn`` console script.

    User errors (:class:`toolkit.errors.TaskfnError`, missing files, a path the operating
    system refuses: a directory for a file, no permission) are printed on one line to stderr
    with exit code 2; no traceback.
    """
    try:
        rv = app(args=argv, standalone_mode=False)
        # with standalone_mode=False, click/typer *return* the code of an Exit
        # (typer turns Ctrl-C into Exit(130)) instead of raising it
        if isinstance(rv, int) and not isinstance(rv, bool) and rv != 0:
            if rv == 130:
                print("taskfn: interrupted", file=sys.stderr)
            return rv
    except TaskfnError as exc:
        print(f"taskfn: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"taskfn: error: {exc.filename}: file not found", file=sys.stderr)
        return 2
    except (IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        # last resort: the commands check their paths first; a path refused by the OS is still bad input
        print(f"taskfn: error: {_os_error_text(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taskfn: interrupted", file=sys.stderr)
        return 130
    except typer.Exit as exc:  # raised by commands to set the exit code
        return int(exc.exit_code or 0)
    except Exception as exc:  # click usage errors (typer vendors click) and friends
        name = type(exc).__name__
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):  # ClickException family
            exc.show()
            return int(exc.exit_code)
        if name == "Abort":
            print("taskfn: aborted", file=sys.stderr)
            return 1
        raise
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
