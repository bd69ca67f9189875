"""The CLI's structure: importable module-level commands, the same commands and flags as before, no private imports."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import typer.main

from toolkit.cli import _common, app, cmd_contact, cmd_document, cmd_report, cmd_simulate, main
from toolkit.cli.cmd_robust import certify, domain, radius, worst_case
from toolkit.cli.cmd_sweep import bench, plot, sweep
from toolkit.errors import InputError, TaskfnError

CLI_DIR = Path(_common.__file__).parent

#: ``taskfn --help``: the commands in the order of the workflow (toolkit.cli.WORKFLOW: report, robustness,
#: sweeps, tuning, contact, simulation, document)
COMMANDS = ["report", "worst-case", "radius", "certify", "domain", "sweep", "bench", "plot", "tune", "check", "contact",
            "simulate", "document"]

#: (option strings, default, required) of every parameter, as before the restructure (but --margin:
#: the positivity rule's DEFAULT_MARGIN = 1e-9 everywhere, formerly 0 in the robustness commands)
FLAGS = {
    "report": [("system", None, False), ("--json", False, False), ("--samples", None, False), ("--seed", 0, False),
               ("-o --output", None, False), ("--robust --no-robust", True, False), ("--recompute", False, False)],
    "worst-case": [("system", None, False), ("--of", None, False), ("--condition", "sym", False),
                   ("--scale", 1.0, False), ("--samples", None, False), ("--starts", 4, False), ("--seed", 0, False),
                   ("--json", False, False), ("-o --output --json-file", None, False), ("--plot", None, False)],
    "radius": [("system", None, False), ("--of", None, False), ("--condition", "sym", False),
               ("--margin", 1e-09, False), ("--max-scale", 20.0, False), ("--weakest", 5, False),
               ("--json", False, False), ("-o --output --json-file", None, False), ("--plot", None, False)],
    "certify": [("system", None, False), ("--of", None, False), ("--params", None, False), ("--scale", 1.0, False),
                ("--margin", 1e-09, False), ("--max-cells", 2000, False), ("--cells", False, False),
                ("--json", False, False), ("-o --output --json-file", None, False), ("--plot", None, False)],
    "domain": [("system", None, False), ("--of", None, False), ("--with-errors --nominal-only", True, False),
               ("--t-range", 250.0, False), ("--r-range", 60.0, False), ("--grid", 61, False), ("--condition", "sym", False),
               ("--margin", 1e-09, False),
               ("--json", False, False), ("-o --output --json-file", None, False), ("--plot", None, False)],
    "sweep": [("system", None, False), ("--params", None, False), ("--grid", None, False), ("--samples", None, False),
              ("--method", "sobol", False), ("--seed", 0, False), ("--fix", None, False), ("--range", None, False),
              ("-o --output", None, True), ("--chunk", None, False), ("--backend", "auto", False),
              ("--quantities", None, False), ("--margin", 1e-09, False),
              ("--threads", 0, False), ("--workers", None, False), ("--scheduler", None, False),
              ("--resume", False, False), ("--overwrite", False, False), ("--store-theta", False, False), ("--map", None, False),
              ("--of --map-output", None, False), ("--json", False, False), ("--quiet", False, False)],
    "bench": [("system", None, False), ("--points", 1000000, False), ("--repeats", 9, False), ("--threads", 0, False),
              ("--isa", "native", False), ("--json", False, False), ("-o --output", None, False)],
    "plot": [("results", None, True), ("-o --output", None, True), ("--of", None, False),
             ("--quantity", None, False), ("--x", None, False), ("--y", None, False), ("--at", None, False),
             ("--margin", None, False), ("--json", False, False)],
    "simulate": [("design", None, False), ("--scenario -s", None, True), ("--seeds", 3, False), ("--workers", 1, False),
                 ("-o --output --outdir", "sim-out", False), ("--short", False, False), ("--calib-scale", 1.0, False),
                 ("--elastic-arm", False, False), ("--time-constants", None, False),
                 ("--envelope", None, False)],
    "contact": [("design", None, False), ("--envelope", None, False), ("--grid", "9,5,3", False), ("--plot", None, False),
                ("--json", False, False), ("-o --output --json-file", None, False)],
    "document": [("source", None, False), ("-o --output", "design-document", False), ("--sim", [], False),
                 ("--samples", None, False), ("--seed", 0, False)],
}

#: command name → the module-level function that implements it
FUNCTIONS = {
    "document": cmd_document.document, "report": cmd_report.report, "worst-case": worst_case, "radius": radius,
    "certify": certify, "domain": domain, "simulate": cmd_simulate.simulate, "sweep": sweep, "bench": bench,
    "plot": plot, "contact": cmd_contact.contact,
}


def _flags(cmd) -> list[tuple]:
    out = []
    for p in cmd.params:
        d = str(p.default) if isinstance(p.default, Path) else p.default
        out.append((" ".join([*p.opts, *p.secondary_opts]), d, p.required))
    return out


def test_help_lists_the_same_commands_in_the_same_order(capsys):
    assert list(typer.main.get_command(app).list_commands(None)) == COMMANDS
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    pos = [out.find(f"\n  {c} ") for c in COMMANDS]
    assert -1 not in pos, out
    assert pos == sorted(pos)


def test_version_and_short_help(capsys):
    from toolkit._version import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"taskfn {__version__}"
    assert main(["-h"]) == 0
    out = capsys.readouterr().out
    # the whole first paragraph of each command's docstring, not cut at "eq. "
    assert "Stability report: nominal conditions (eq. 9, 14-17, 26)" in " ".join(out.split())


def test_help_shows_units_and_no_bool_metavar(capsys):
    assert main(["domain", "-h"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "Translation half-range [mm]." in out and "Rotation half-range [deg]." in out
    assert main(["simulate", "--help"]) == 0
    out = capsys.readouterr().out
    assert "<bool>" not in out and "--short " in out


@pytest.mark.parametrize("name", sorted(FLAGS))
def test_flags_and_defaults_unchanged(name):
    cmd = typer.main.get_command(app).commands[name]
    assert _flags(cmd) == FLAGS[name]


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_each_command_is_an_importable_module_level_function(name):
    fn = FUNCTIONS[name]
    assert callable(fn) and "." not in fn.__qualname__  # not a closure inside register()
    registered = {c.name: c.callback for c in app.registered_commands}
    assert registered[name] is fn


def test_sweep_called_directly_rejects_grid_and_samples_together():
    with pytest.raises(InputError, match="exactly one of --grid COUNTS or --samples N"):
        sweep(None, grid="3", samples=4, output=Path("never-written.nc"))
    assert not Path("never-written.nc").exists()


def test_certify_called_directly_needs_two_params_for_a_plot(tmp_path):
    with pytest.raises(InputError, match="exactly two --params"):
        certify(None, outputs=["left"], params="left.u0_px", plot=tmp_path / "c.png")
    assert not (tmp_path / "c.png").exists()


def test_report_called_directly_prints_and_writes_the_same_json(tmp_path, capsys):
    path = tmp_path / "r.json"
    cmd_report.report(None, json_out=True, samples=64, seed=0, output=path, robust=False)
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(path.read_text()) == printed
    assert "robustness" not in printed
    assert printed["nominal"]["combinations"]["cover"]["lambda_min_sym"] == pytest.approx(1.0, abs=1e-9)


def test_key_values_and_split_list():
    assert _common.split_list(" a, b,,c ") == ["a", "b", "c"]
    assert _common.split_list(None) == []
    assert _common.key_values(["a=1,b=-2.5", "c=3e-1"], "--fix") == {"a": 1.0, "b": -2.5, "c": 0.3}
    with pytest.raises(InputError, match="--fix: expected key=value, got 'a'"):
        _common.key_values(["a"], "--fix")
    with pytest.raises(InputError, match="--at: b: not a number: 'x'"):
        _common.key_values(["b=x"], "--at")


def test_emit_json_writes_atomically_and_prints_only_with_json(tmp_path, capsys):
    import numpy as np

    path = tmp_path / "out.json"
    assert _common.emit_json({"x": np.float64(0.5)}, False, path) is False
    assert capsys.readouterr().out == ""
    assert path.read_text() == '{\n  "x": 0.5\n}\n'
    assert _common.emit_json({"x": 1}, True, None) is True
    assert json.loads(capsys.readouterr().out) == {"x": 1}


def test_user_errors_of_the_library_exit_2_on_one_line(capsys):
    # an unknown output: the library raises (InputError, a TaskfnError), main() prints one line, exit 2
    assert issubclass(InputError, TaskfnError)
    assert main(["radius", "--of", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("taskfn: error:") and "nope" in err and len(err.strip().splitlines()) == 1


def _private_library_imports(path: Path) -> list[str]:
    bad = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith(("toolkit", "sims")):
            if node.module.startswith("toolkit.cli"):
                continue
            bad += [f"{path.name}: from {node.module} import {a.name}" for a in node.names
                    if a.name.startswith("_") and not (a.name.startswith("__") and a.name.endswith("__"))]  # dunders are public
            bad += [f"{path.name}: {node.module}" for part in node.module.split(".")
                    if part.startswith("_") and part != "_version"]  # toolkit._version: a base module
    return bad


def test_the_cli_imports_no_private_library_names():
    files = sorted(CLI_DIR.glob("*.py"))
    assert len(files) >= 7
    assert [b for f in files for b in _private_library_imports(f)] == []
