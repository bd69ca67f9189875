"""What the commands print fits 80 columns: no line longer, no cell cut short with '…' (rich's ellipsis).

The commands run through :func:`toolkit.cli.main` with ``COLUMNS=80`` (pytest's captured stdout is not
a terminal, as in ``taskfn … | cat``); the bench table is also rendered from a fixed result into a
``Console(width=80)``, so that its layout is tested without timing anything.
"""

from __future__ import annotations

import json

import pytest
from rich.console import Console

from toolkit.cli import cmd_robust, main
from toolkit.cli._common import si, sig3

WIDTH = 80


def _lines(text: str) -> list[str]:
    return [line.rstrip() for line in text.splitlines()]


def _assert_fits(text: str, width: int = WIDTH, skip: tuple[str, ...] = ()) -> None:
    """Every line ≤ width (lines starting with ``skip`` aside) and no '…' anywhere."""
    lines = [line for line in _lines(text) if not line.startswith(skip)]
    assert all(len(line) <= width for line in lines), [line for line in lines if len(line) > width]
    assert "…" not in text, [line for line in lines if "…" in line]


@pytest.fixture
def columns80(monkeypatch):
    monkeypatch.setenv("COLUMNS", str(WIDTH))


def test_numbers_have_three_significant_digits_and_no_exponent_plus():
    assert [sig3(x) for x in (0.0257, 79.16, 3079.97, 11799.5, 2.444e7, -2.345e-13, None)] == \
        ["0.0257", "79.2", "3080", "11800", "2.44e7", "-2.35e-13", "—"]
    assert [si(x, "points/s") for x in (793.7, 3390.0, 113_000.0, 2_444_538.9)] == \
        ["794 points/s", "3.39 k points/s", "113 k points/s", "2.44 M points/s"]


def _bench_result() -> dict:
    rows = []
    for b in ("compiled", "compiled-exact"):
        for what, pps in (("margins", 2.44e6), ("M + lambda_min_sym", 5.05e6), ("M only", 9.37e6),
                          ("margins, lane QR", 3.89e5)):
            rows.append({"backend": b, "what": what, "isa": "x86-64-v3", "vector_width": 4, "points": 1_000_000,
                         "points_per_second": pps, "points_per_cpu_second": pps * 1.01,
                         "speedup_vs_loop": pps / 794.0, "speedup_vs_numpy": pps / 3.09e4,
                         **({"fraction_of_M_only": pps / 9.37e6} if what == "margins" else {})})
    for b, pps, m in (("casadi", 2.78e4, 20000), ("numpy", 3.09e4, 20000), ("loop", 794.0, 300)):
        rows.append({"backend": b, "what": "margins", "isa": None, "vector_width": None, "points": m,
                     "points_per_second": pps, "points_per_cpu_second": pps, "speedup_vs_loop": pps / 794.0,
                     "speedup_vs_numpy": pps / 3.09e4})
    rows.append({"backend": "compiled", "what": "margins", "isa": "x86-64-v4", "error": "no AVX-512 [here]"})
    return {"system": "pa10-two-cameras-and-force", "n_params": 25, "outputs": ["a"] * 5, "threads": 1,
            "repeats": 1, "cpu_model": "AMD EPYC", "cpu_count": 2,
            "load_average": [0.7919921875, 1.09033203125, 1.4072265625], "rows": rows}


def test_bench_table_fits_80_columns_and_keeps_every_digit():
    from toolkit.cli.cmd_sweep import _print_bench

    con = Console(width=WIDTH, record=True)
    _print_bench(_bench_result(), con)
    text = con.export_text()
    _assert_fits(text)
    assert "load average 0.79 1.09 1.41 " in text                        # not the raw list
    # both compiled backends by name, their speeds in three digits
    assert "compiled-exact   x86-64-v3 (4)" in text and "compiled         x86-64-v3 (4)" in text
    assert "2.44 M" in text and "e+" not in text
    # the columns left out at 80 columns are named, the error is said in a line of its own (markup kept)
    assert "not shown at 80 columns:" in text and "compiled margins (x86-64-v4): no AVX-512 [here]" in text
    wide = Console(width=140, record=True)
    _print_bench(_bench_result(), wide)
    text = wide.export_text()
    assert "not shown" not in text and "per CPU-s" in text


def test_bench_command_at_80_columns(columns80, capsys):
    assert main(["bench", "--points", "2000", "--repeats", "1", "--threads", "1"]) == 0
    out = capsys.readouterr().out
    _assert_fits(out)
    assert "compiled-exact" in out and "load average [" not in out


def test_certify_table_at_80_columns(columns80, capsys):
    assert main(["certify", "--of", "left", "--params", "left.handeye_roll_deg,left.handeye_yaw_deg",
                 "--max-cells", "50"]) == 0
    out = capsys.readouterr().out
    _assert_fits(out, skip=("PROVEN", "NOT PROVEN", "FAIL"))        # the verdict lines: one line each, for grep
    assert "left varies left.handeye_roll_deg, left.handeye_yaw_deg" in out


def _domain_result(output: str, calibration: str) -> dict:
    ext = {a: {"-": 115.0, "+": 78.9} for a in ("tx", "ty", "tz", "rx", "ry", "rz")}
    return {"output": output, "calibration": calibration, "condition": "sym", "c_star": 0.0936,
            "c_star_source": "field_of_view", "axis_extent": ext, "translation_radius_mm": 67.3,
            "rotation_radius_deg": 4.88, "combined_factor": 0.89, "local_minima": [{"in_region": False}]}


def test_domain_table_is_split_to_fit_80_columns(monkeypatch):
    from toolkit.spec.system_file import load_system

    rep = {"results": [_domain_result(o, c) for o in ("left", "right", "cover", "insertion")
                       for c in ("nominal", "worst")]}
    con = Console(width=WIDTH, record=True)
    monkeypatch.setattr(cmd_robust, "console", lambda: con)
    cmd_robust._print_domain(load_system(), rep)
    text = con.export_text()
    _assert_fits(text)
    assert text.count("-115/+78.9") == 6 * 8 and text.count("field of view") == 8   # every cell, whole


def test_sweep_tables_and_plain_progress_at_80_columns(columns80, tmp_path, capsys):
    keys = "left.handeye_roll_deg,left.handeye_yaw_deg"
    assert main(["sweep", "--grid", "11,11", "--params", keys, "-o", str(tmp_path / "g.nc")]) == 0
    cap = capsys.readouterr()
    _assert_fits(cap.out)
    assert "left.handeye…" not in cap.out and f"at: {keys.replace(',', ', ')} where the minimum is" in cap.out
    # outputs that do not depend on the left camera's parameters: the same value at every point
    right = [line for line in _lines(cap.out) if line.lstrip().startswith("right")]
    assert right and all(line.endswith("every point") for line in right)
    # not a terminal: plain progress lines, no squeezed bar
    assert "sweep 121/121 points (100 %)" in cap.err and "━" not in cap.err
    _assert_fits(cap.err)
    assert main(["sweep", "--samples", "2048", "-o", str(tmp_path / "s.nc")]) == 0
    cap = capsys.readouterr()
    _assert_fits(cap.out)
    assert "see --json" not in cap.out and " #" in cap.out       # the point's index, on one line
    rate = [line for line in _lines(cap.out) if line.startswith("backend ")]
    assert rate and "points/s" in rate[0] and "e+" not in rate[0]


def test_sweep_progress_bar_fits_a_terminal_of_80_columns():
    import io

    from toolkit.cli.cmd_sweep import _sweep_progress

    for total in (10_201, 100_000_000):
        con = Console(file=io.StringIO(), width=WIDTH, force_terminal=True, color_system=None)
        prog = _sweep_progress(con, total, hide=False)
        task = prog.add_task("sweep", total=total, rate="163 k points/s", worst="min λ_min(sym M) -5.684e-14 (wrist)")
        prog.update(task, completed=total // 2)
        con.print(prog.get_renderable())
        _assert_fits(con.file.getvalue())
        assert f"{total // 2}/{total}" in con.file.getvalue()


def test_sweep_says_when_its_rate_includes_compiling_the_backend(columns80, tmp_path, capsys, monkeypatch):
    from toolkit.cli import cmd_sweep

    calls = iter([set(), {"taskfn_margins_new.so"}])          # a library appeared in the cache during the run
    monkeypatch.setattr(cmd_sweep, "_compiled_libraries", lambda: next(calls))
    assert main(["sweep", "--samples", "512", "-o", str(tmp_path / "s.nc"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "(includes compiling the backend, done once: the next run reuses it)" in out
    _assert_fits(out)


def test_worst_case_table_at_80_columns(columns80, capsys):
    assert main(["worst-case", "--of", "left", "--of", "wrist", "--of", "insertion"]) == 0
    out = capsys.readouterr().out
    _assert_fits(out)
    assert "semidefinite" in out and "insertion " in out    # the words whole (were 'semidefi…', 'inserti…')
    assert main(["worst-case", "--of", "left", "--scale", "0"]) == 0
    assert "left sym: at θ = 0 (no calibration error)" in capsys.readouterr().out


def test_radius_table_says_the_status_in_words(columns80, capsys):
    assert main(["radius", "--of", "wrist", "--of", "insertion"]) == 0
    out = capsys.readouterr().out
    _assert_fits(out)
    assert "semi exp." in out and "holds to the limit" in out     # the wrist: semi-definite by design, eq. 27
    assert "fails_at_nominal" not in out and "holds_to_limit" not in out
    assert cmd_robust._STATUS_TEXT["fails_at_nominal"] == "fails at θ = 0"     # what another output would say
    # the JSON keeps the names
    assert main(["radius", "--of", "wrist", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["status"] == "fails_at_nominal"


def test_report_follows_columns_and_says_a_sobol_count_that_is_not_a_power_of_2(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", str(WIDTH))
    assert main(["report", "--samples", "3", "--no-robust"]) == 0
    cap = capsys.readouterr()
    # the verdict lines are never wrapped (one line each, for grep): not this test's business
    _assert_fits(cap.out, skip=("PASS", "FAIL", "next:", "taskfn report"))
    assert "UserWarning" not in cap.err and "3 is not a power of 2" in cap.out and "(3 sobol points)" in cap.out
    assert main(["report", "--samples", "1", "--no-robust"]) == 0
    assert "(1 sobol point)" in capsys.readouterr().out
    # a wider COLUMNS is followed too (the notes were wrapped at 100 whatever COLUMNS said)
    monkeypatch.setenv("COLUMNS", "130")
    assert main(["report", "--samples", "4", "--no-robust"]) == 0
    notes = [line for line in _lines(capsys.readouterr().out) if line.startswith("  ")]
    assert max(len(line) for line in notes) > 100 and all(len(line) <= 130 for line in notes)


def test_a_semidefinite_force_sensor_is_labelled_in_sweep_and_radius(columns80, tmp_path, capsys):
    # the wrist (rank-1 point contact, eq. 27) is 0 up to rounding by design: the sweep's table says "semi exp."
    # as `taskfn report` does, its progress line shows the worst of the outputs that must be positive, and
    # `taskfn radius` says why there is no radius instead of "fails at θ = 0"
    assert main(["sweep", "--samples", "256", "-o", str(tmp_path / "s.nc")]) == 0
    cap = capsys.readouterr()
    wrist = [line for line in _lines(cap.out) if line.lstrip().startswith("wrist")]
    assert len(wrist) == 2 and all("semi exp." in line and "%" not in line for line in wrist)
    assert "semi exp.: wrist semi-definite by design (rank-1 point contact, eq. 27)" in " ".join(cap.out.split())
    assert "(wrist)" not in cap.err and "min λ_min(sym M) " in cap.err
    assert main(["radius", "--of", "wrist"]) == 0
    said = " ".join(capsys.readouterr().out.split())
    assert "semi exp." in said and "fails at θ = 0" not in said
    assert "wrist: semi-definite by design (rank-1 point contact, eq. 27): λ_min = 0 at θ = 0" in said
