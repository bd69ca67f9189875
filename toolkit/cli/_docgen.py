"""docs/cli.md, generated from the CLI itself: ``python -m toolkit.cli._docgen > docs/cli.md``.

Every command of :data:`toolkit.cli.app` in the order of ``taskfn --help``, with its usage line, its
help text and a table of its arguments and options (spellings, value type, default, help) as click
renders them. ``tests/cli/test_cli_doc.py`` fails when docs/cli.md is not what this prints.
"""

from __future__ import annotations

import click
import typer

HEADER = """# Command-line reference

Generated from the CLI (`python -m toolkit.cli._docgen > docs/cli.md`); do not edit by hand.

**Exit codes:** `report`, `check`, `tune` and `document` end with one verdict line
(`PASS …` / `FAIL …`; on stderr with `--json`, except `report --json`, whose verdict
is the JSON's `verdict`), `certify` with PROVEN / REFUTED / UNDECIDED, `contact`
with one line per combination (`INSERTS` / `FAILS`) and `simulate` with
CONFIRMED / REFUTED / UNDECIDED: 0 when the verdict holds, 1 when a condition fails
or is not decided (named); `tune` and `document` write their files in both cases. The other commands exit 0 once they have done their job, even
when the margins they print are negative. 2 — bad input (one line naming the
file, the key and what was expected; no traceback); 130 — interrupted (long work is
kept: `sweep --resume`, `simulate` writes what finished).

**One vocabulary:** `-o/--output` is always the path a command writes (a file, or a
folder for `tune`, `simulate` and `document`); `--of NAME` picks the subsystem or
combination; `--json` is always a flag that prints JSON on stdout; `--plot`/`--map`
write a figure. The former spellings `--json-file` (except in `tune`, where `-o` is
the design file and `--json-file` writes the tables), `--outdir` and `--map-output`
still work for one release; `--output NAME` in the robustness commands is refused
with a pointer to `--of NAME`.

`-h`/`--help` on any command prints its options; `taskfn --version` the version.
"""


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def render_cli_markdown() -> str:
    """The Markdown reference of every command (the content of docs/cli.md)."""
    from toolkit.cli import app

    group = typer.main.get_command(app)
    out = [HEADER]
    root = click.Context(group, info_name="taskfn")
    for name in group.list_commands(root):
        cmd = group.commands[name]
        ctx = click.Context(cmd, info_name=name, parent=root)
        pieces = " ".join(cmd.collect_usage_pieces(ctx))
        out += [f"## `taskfn {name}`", "", "```text", f"taskfn {name} {pieces}".rstrip(), "```", "",
                " ".join((cmd.help or "").split("\n\n")[0].split()), ""]
        rest = (cmd.help or "").split("\n\n")[1:]
        for para in rest:
            out += [" ".join(para.split()), ""]
        rows = []
        for p in cmd.params:
            rec = p.get_help_record(ctx)
            if rec is None:            # hidden
                continue
            spelling, text = rec
            rows.append(f"| `{_cell(spelling)}` | {_cell(text)} |")
        if rows:
            out += ["| argument / option | meaning [unit], default |", "|---|---|", *rows, ""]
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(render_cli_markdown(), end="")
