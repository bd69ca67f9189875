"""CLI: taskfn sweep / plot / bench through toolkit.cli.main."""

from __future__ import annotations

import json

import pytest

from toolkit.analysis.sweeps import open_results, summary_of
from toolkit.cli import main


def test_sweep_grid_map_and_plot(tmp_path, capsys):
    out = tmp_path / "g.nc"
    rc = main(["sweep", "--params", "left.handeye_yaw_deg,wrist.normal_tilt_x_deg", "--grid", "12,9", "-o", str(out),
               "--map", str(tmp_path / "m.png"), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["summary"]["n_points"] == 108
    assert res["map"]["output"] == "cover"
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ds = open_results(out)
    assert ds["lambda_min_sym"].shape == (12, 9, 5)
    assert summary_of(ds) == res["summary"]
    ds.close()
    rc = main(["plot", str(out), "-o", str(tmp_path / "m.svg"), "--of", "insertion", "--quantity", "min_real_eig", "--json"])
    assert rc == 0
    info = json.loads(capsys.readouterr().out)
    assert info["x"] == "wrist.normal_tilt_x_deg" and info["y"] == "left.handeye_yaw_deg"
    assert (tmp_path / "m.svg").read_text().lstrip().startswith("<?xml")
    # the table, once
    assert main(["sweep", "--params", "left.u0_px", "--grid", "5", "-o", str(tmp_path / "one.nc"), "--quiet"]) == 0
    assert "lambda_min_sym" in capsys.readouterr().out


def test_sweep_samples_and_resume_flag(tmp_path, capsys):
    out = tmp_path / "s.nc"
    assert main(["sweep", "--samples", "3000", "--chunk", "1000", "-o", str(out), "--quiet", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["run"]["chunks_computed"] == 3
    assert main(["sweep", "--samples", "3000", "-o", str(out), "--quiet"]) == 2  # exists
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize("argv, msg", [
    (["sweep", "--params", "left.nope", "--grid", "3", "-o", "x.nc"], "unknown error parameter"),
    (["sweep", "--grid", "3", "--samples", "4", "-o", "x.nc"], "exactly one"),
    (["sweep", "--params", "left.u0_px", "--grid", "a", "-o", "x.nc"], "integers"),
    (["sweep", "--samples", "10", "--method", "halton", "-o", "x.nc"], "sampling method"),
    (["sweep", "--samples", "10", "--backend", "gpu", "-o", "x.nc"], "backend"),
])
def test_user_errors_exit_2_on_one_line(tmp_path, monkeypatch, capsys, argv, msg):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1


def test_plot_needs_a_grid(tmp_path, capsys):
    out = tmp_path / "s.nc"
    assert main(["sweep", "--samples", "100", "-o", str(out), "--quiet"]) == 0
    assert main(["plot", str(out), "-o", str(tmp_path / "m.png")]) == 2
    assert "grid" in capsys.readouterr().err


def test_bench_runs_and_reports_ratios(tmp_path, capsys):
    rc = main(["bench", "--points", "20000", "--repeats", "1", "--json", "-o", str(tmp_path / "b.json")])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    rows = {(r["backend"], r["what"]): r for r in res["rows"]}
    assert rows[("loop", "margins")]["speedup_vs_loop"] == 1.0
    assert rows[("compiled", "margins")]["points_per_second"] > 0
    assert json.loads((tmp_path / "b.json").read_text()) == res
    # every compiled row names its ISA and the vector width of its library; the machine is named
    assert res["cpu_model"] and res["isas"] == ["native"]
    comp = [r for r in res["rows"] if r["backend"].startswith("compiled")]
    assert comp and all(r["isa"] == "native" and r["vector_width"] in (1, 2, 4, 8) for r in comp)
    # the ratio to the M-only row is reported (a timing: its value is the benchmark's business, not a test's;
    # at 20 000 points and one repeat it came out 1.009 once on a shared machine)
    frac = rows[("compiled", "margins")]["fraction_of_M_only"]
    assert frac > 0 and frac == frac and frac != float("inf")


def test_bench_isa_levels_side_by_side(capsys):
    """`--isa all` builds every x86-64 level this CPU executes; each row says which, with its width."""
    from toolkit.native import codegen

    rc = main(["bench", "--points", "2000", "--repeats", "1", "--isa", "all", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["isas"] == list(codegen.executable_isas())
    for isa in res["isas"]:
        rows = [r for r in res["rows"] if r.get("isa") == isa]
        assert {r["what"] for r in rows} >= {"margins", "M only"}
        if isa != "native":
            assert {r["vector_width"] for r in rows} == {codegen.ISA_LEVELS[isa][1]}


def test_bench_isa_is_checked(capsys, monkeypatch):
    assert main(["bench", "--points", "1000", "--isa", "x86-64-v9"]) == 2
    assert "--isa" in capsys.readouterr().err
    # a level this CPU cannot execute is skipped and said; with nothing left it is a user error
    from toolkit.native import codegen

    monkeypatch.setattr(codegen.platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(codegen, "cpu_flags", lambda: frozenset({"sse2"}))
    assert main(["bench", "--points", "1000", "--isa", "x86-64-v3"]) == 2
    err = capsys.readouterr().err
    assert "cannot execute x86-64-v3" in err and "avx2" in err
