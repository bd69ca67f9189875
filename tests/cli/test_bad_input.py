"""Bad input on the command line: one clear error naming the option or file, exit 2, nothing written.

Exit 1 means "a condition fails" and is never the answer to bad input; a traceback never is.
"""

from __future__ import annotations

import pytest

from toolkit.cli import main


def _usage_error(capsys, argv, option: str) -> str:
    """``argv`` is refused by the option parser (exit 2) with an error line naming ``option``, no traceback."""
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert "Traceback" not in err and out == ""
    line = err.strip().splitlines()[-1]
    assert line.startswith("Error: Invalid value for") and f"'{option}'" in line, err
    return line


# ---------------------------------------------------------------------------
# 1. a negative --seed
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["report", "--seed", "-1", "--no-robust"],
    ["worst-case", "--of", "left", "--seed", "-1"],
    ["sweep", "--samples", "100", "--seed", "-1", "-o", "{tmp}/y.nc"],
    ["document", "--seed", "-1", "-o", "{tmp}/doc"],
    ["tune", "--seed", "-1", "-o", "{tmp}/d.toml"],
], ids=lambda a: a[0])
def test_negative_seed_is_a_usage_error(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    line = _usage_error(capsys, argv, "--seed")
    assert "0" in line
    assert list(tmp_path.iterdir()) == []      # nothing written (the sweep's checkpoints included)


# ---------------------------------------------------------------------------
# 2. a directory where a file is expected (and a file where a directory is)
# ---------------------------------------------------------------------------

def _one_line_error(capsys, argv) -> str:
    """``argv`` exits 2 with one ``taskfn: error:`` line on stderr, nothing on stdout, no traceback."""
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("taskfn: error: "), err
    return lines[0]


@pytest.mark.parametrize("argv", [
    ["report", "{d}"],
    ["check", "{d}"],
    ["radius", "{d}"],
    ["document", "{d}", "-o", "{tmp}/doc"],
    ["simulate", "{d}", "--scenario", "cover", "--short", "-o", "{tmp}/sim"],
    ["plot", "{d}", "-o", "{tmp}/m.png"],
    ["report", "-o", "{d}", "--no-robust"],             # was: the PASS table printed, then a traceback at os.replace
    ["radius", "--of", "left", "-o", "{d}"],
    ["worst-case", "--of", "left", "--plot", "{d}"],
    ["sweep", "--samples", "100", "-o", "{d}", "--overwrite"],   # was: a traceback from unlink
    ["sweep", "--params", "left.u0_px,left.v0_px", "--grid", "3", "-o", "{tmp}/g.nc", "--map", "{d}"],
    ["plot", "{tmp}/absent.nc", "-o", "{d}"],
    ["bench", "--points", "1000", "-o", "{d}"],
    ["contact", "-o", "{d}"],
    ["tune", "--json-file", "{d}"],
], ids=lambda a: "-".join(x for x in a[:3] if "{" not in x))
def test_a_directory_for_a_file_is_one_line_before_any_work(argv, tmp_path, capsys):
    d = tmp_path / "somedir"
    d.mkdir()
    argv = [a.replace("{d}", str(d)).replace("{tmp}", str(tmp_path)) for a in argv]
    assert _one_line_error(capsys, argv) == f"taskfn: error: {d}: is a directory, expected a file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["somedir"] and list(d.iterdir()) == []


@pytest.mark.parametrize("argv, msg", [
    (["report", "-o", "{f}/r.json", "--no-robust"], "{f}/r.json: {f} is not a directory"),
    (["tune", "-o", "{f}/d.toml"], "{f}/d.toml: {f} is not a directory"),
    (["document", "-o", "{f}"], "{f}: is a file, expected a directory"),
    (["simulate", "--scenario", "cover", "--short", "-o", "{f}"], "{f}: is a file, expected a directory"),
    (["tune", "--plots", "{f}"], "{f}: is a file, expected a directory"),
], ids=lambda a: a[0] if isinstance(a, list) else "")
def test_a_file_where_a_directory_is_needed(argv, msg, tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep\n")
    argv = [a.replace("{f}", str(f)) for a in argv]
    assert _one_line_error(capsys, argv) == "taskfn: error: " + msg.replace("{f}", str(f))
    assert f.read_text() == "keep\n" and [p.name for p in tmp_path.iterdir()] == ["afile"]


@pytest.mark.parametrize("exc, text", [
    (IsADirectoryError(21, "Is a directory", "/x/d"), "/x/d: is a directory, expected a file"),
    (NotADirectoryError(20, "Not a directory", "/x/f/y"), "/x/f/y: not a directory"),
    (PermissionError(13, "Permission denied", "/x/r.json"), "/x/r.json: permission denied"),
])
def test_a_path_the_os_refuses_is_bad_input_as_a_last_resort(exc, text, monkeypatch, capsys):
    import toolkit.cli.cmd_report as cmd_report

    def refuse(path):
        raise exc

    monkeypatch.setattr(cmd_report, "load_system", refuse)
    assert _one_line_error(capsys, ["report"]) == f"taskfn: error: {text}"


def test_atomic_writes_refuse_a_directory_before_writing(tmp_path):
    from toolkit.errors import InputError
    from toolkit.io import write_text_atomic

    with pytest.raises(InputError, match="is a directory, expected a file"):
        write_text_atomic(tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# 3. plot --at: a key that is not a held grid dimension
# ---------------------------------------------------------------------------

GRID_PARAMS = ("left.u0_px", "left.v0_px", "left.fx_scale")


@pytest.fixture(scope="module")
def grid_nc(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid") / "g.nc"
    assert main(["sweep", "--params", ",".join(GRID_PARAMS), "--grid", "3,3,2", "--backend", "numpy",
                 "-o", str(out), "--quiet", "--json"]) == 0
    return out


@pytest.mark.parametrize("at, msg", [
    ("nope=3", "at 'nope': not a grid dimension of the results (grid dimensions: " + ", ".join(GRID_PARAMS) + ")"),
    ("left.skew_px=0", "at 'left.skew_px': not a grid dimension of the results (grid dimensions: "),
    ("left.v0_px=1", "at 'left.v0_px': is the map's x axis; 'at' holds the other grid dimensions (left.fx_scale)"),
])
def test_plot_at_refuses_a_key_it_would_ignore(at, msg, grid_nc, tmp_path, capsys):
    capsys.readouterr()
    png = tmp_path / "s.png"
    line = _one_line_error(capsys, ["plot", str(grid_nc), "-o", str(png), "--of", "left",
                                    "--x", "left.v0_px", "--y", "left.u0_px", "--at", at])
    assert line.startswith("taskfn: error: " + msg), line
    assert not png.exists()


def test_plot_at_holds_a_grid_dimension(grid_nc, tmp_path, capsys):
    import json

    capsys.readouterr()
    assert main(["plot", str(grid_nc), "-o", str(tmp_path / "s.png"), "--of", "left", "--x", "left.v0_px",
                 "--y", "left.u0_px", "--at", "left.fx_scale=0.1", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["x"] == "left.v0_px" and info["y"] == "left.u0_px"
    assert info["held"]["left.fx_scale"] == pytest.approx(0.1)   # the grid's nearest value: its upper bound
    assert (tmp_path / "s.png").stat().st_size > 1000


# ---------------------------------------------------------------------------
# 4. a margin that is not finite
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["radius", "--of", "left", "--margin", "inf"],                                   # was: exit 0
    ["certify", "--of", "left", "--params", "left.fx_scale,left.u0_px", "--margin", "-inf"],   # was: PROVEN, exit 0
    ["certify", "--of", "left", "--margin", "nan"],
    ["domain", "--of", "left", "--margin", "inf"],
    ["sweep", "--samples", "100", "-o", "{tmp}/s.nc", "--margin", "-inf"],
    ["plot", "{tmp}/g.nc", "-o", "{tmp}/m.png", "--margin", "inf"],
], ids=lambda a: f"{a[0]}-{a[-1]}")
def test_a_margin_that_is_not_finite_is_a_usage_error(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    line = _usage_error(capsys, argv, "--margin")
    assert line.endswith(f"must be a finite number, got {float(argv[-1])!r}")
    assert list(tmp_path.iterdir()) == []


def test_plot_slice_refuses_a_margin_that_is_not_finite(grid_nc, tmp_path):
    from toolkit.analysis.sweeps import open_results
    from toolkit.errors import InputError
    from toolkit.present.sweep_plots import plot_slice

    ds = open_results(grid_nc)
    try:
        with pytest.raises(InputError, match=r"^margin must be a finite number, got inf$"):
            plot_slice(ds, tmp_path / "m.png", "left", margin=float("inf"))
    finally:
        ds.close()
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# 6. taskfn simulate names its options, not the Python parameters
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("option, value, expected", [
    ("--calib-scale", "-1", "greater than or equal to 0"),     # was: "calib_scale must be ≥ 0, got -1.0"
    ("--calib-scale", "inf", "must be a finite number, got inf"),
    ("--workers", "0", "greater than or equal to 1"),          # was: "workers must be ≥ 1, got 0"
    ("--seeds", "0", "greater than or equal to 1"),
])
def test_simulate_errors_name_the_option(option, value, expected, tmp_path, capsys):
    line = _usage_error(capsys, ["simulate", "--scenario", "cover", "--short", "-o", str(tmp_path / "sim"),
                                 option, value], option)
    assert line.endswith(expected) and "calib_scale" not in line
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# 7. taskfn check on a design file with a system file's schema
# ---------------------------------------------------------------------------

def test_check_says_the_schema_is_wrong_first(tmp_path, capsys):
    import tomllib

    from toolkit.spec import load_system
    from toolkit.spec.design_file import SCHEMA, design_from_system, save_design

    p = save_design(design_from_system(load_system()), tmp_path / "d.toml")
    text = p.read_text(encoding="utf-8")
    assert tomllib.loads(text)["schema"] == SCHEMA
    p.write_text(text.replace(f'schema = "{SCHEMA}"', 'schema = "taskfn.system/1"', 1), encoding="utf-8")
    line = _one_line_error(capsys, ["check", str(p)])
    assert line.startswith(f"taskfn: error: {p}: schema: 'taskfn.system/1' is a system file's schema, but this is "
                           f"a design file (it has [system]")
    assert line.endswith(f"a design file has schema = {SCHEMA!r}") and "unknown key" not in line
