"""`taskfn report`: the data, the JSON, the CLI and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolkit.cli import main
from toolkit.present.report import build_report
from toolkit.spec.system_file import default_system_path, load_system

#: exact algebra through pinv / Cholesky of 12×6 matrices with cond ≈ 500
ALG_TOL = 1e-9


@pytest.fixture(scope="module")
def report():
    return build_report(load_system(), n_samples=512, seed=3)


def test_eq9_nominal_combination_is_identity(report):
    for name, c in report["nominal"]["combinations"].items():
        assert c["eq9_residual"] < ALG_TOL, name
    cover = report["nominal"]["combinations"]["cover"]
    assert cover["identity_residual"] < ALG_TOL
    assert cover["lambda_min_sym"] == pytest.approx(1.0, abs=ALG_TOL)


def test_eq27_point_contact_is_semidefinite_and_sum_definite(report):
    wrist = report["nominal"]["subsystems"]["wrist"]
    assert wrist["definiteness"] == "semidefinite"
    assert wrist["rank"] == 1
    ins = report["nominal"]["combinations"]["insertion"]
    assert ins["definiteness"] == "definite"
    # 0.5·I (camera) + 0.5·(k/b) n nᵀ: smallest eigenvalue of the sum is 0.5
    assert ins["lambda_min_sym"] == pytest.approx(0.5, abs=ALG_TOL)


def test_sampled_min_never_above_nominal(report):
    for name, r in report["sampled"]["results"].items():
        nom = report["nominal"]["subsystems"].get(name) or report["nominal"]["combinations"][name]
        assert r["lambda_min_sym"]["min"] <= nom["lambda_min_sym"] + ALG_TOL, name
        assert r["lambda_min_sym"]["fraction_semidefinite"] >= r["lambda_min_sym"]["fraction_positive"]


def test_sampled_worst_point_reproduces(report):
    system = load_system()
    r = report["sampled"]["results"]["cover"]["lambda_min_sym"]
    th = system.errors_from_dict({k: v["value"] for k, v in r["at"].items()})
    M = system.matrices(th)["cover"]
    lam = np.linalg.eigvalsh(0.5 * (M + M.T))[0]
    assert lam == pytest.approx(r["min"], abs=ALG_TOL)
    assert all(k.split(".")[0] in ("left", "right") for k in r["at"])


def test_drivers_name_depth_first_for_cameras(report):
    # Depth underestimation (ẑ = 0.7 z) is the largest one-at-a-time effect on a camera
    d = report["sampled"]["results"]["left"]["drivers"][0]
    assert d["parameter"] == "left.depth_scale" and d["at"] == pytest.approx(-0.3)


def test_cli_report_json(capsys):
    assert main(["report", "--json", "--samples", "64"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["system"]["file"] == str(default_system_path())
    assert set(out["nominal"]["subsystems"]) == {"left", "right", "wrist"}
    assert out["sampled"]["verdict"] == "sampled"


def test_cli_report_table_and_output_file(tmp_path, capsys):
    dest = tmp_path / "r.json"
    assert main(["report", "--samples", "64", "-o", str(dest)]) == 0
    text = capsys.readouterr().out
    assert "eq. (9)" in text and "cover" in text
    assert json.loads(dest.read_text())["sampled"]["n_samples"] == 64
    # one verdict, the point-contact wrist labelled as expected semi-definite (eq. 27), and what to run next
    assert "PASS  every stability condition holds" in text and "wrist semi-definite as expected" in text
    assert "next: taskfn certify" in text
    v = json.loads(dest.read_text())["verdict"]
    assert v["holds"] and v["failed"] == []
    assert {c["output"]: c["expected"] for c in v["conditions"]}["wrist"] == "semidefinite"


def test_cli_report_fails_with_exit_1_naming_the_condition(tmp_path, capsys):
    # ±120° of hand-eye yaw: eq. 17 fails on part of the box (λ_min(sym M) < 0), with the default options
    bad = tmp_path / "yaw.toml"
    bad.write_text(default_system_path().read_text().replace("handeye_yaw_deg = [-5.0, 5.0]",
                                                             "handeye_yaw_deg = [-120.0, 120.0]"))
    assert main(["report", str(bad), "--samples", "256"]) == 1
    text = capsys.readouterr().out
    assert "FAIL  left: λmin(sym M) ≥ 1e-9 (eq. 17, P = I): min -" in text
    assert "FAIL  4 of 5 stability conditions fail: left, right, cover, insertion" in text
    assert "PASS" not in text
    assert main(["report", str(bad), "--samples", "256", "--json", "--no-robust"]) == 1
    v = json.loads(capsys.readouterr().out)["verdict"]
    assert not v["holds"] and v["failed"] == ["left", "right", "cover", "insertion"]
    worst = {c["output"]: c for c in v["conditions"]}
    assert worst["left"]["value"] < 0 < worst["left"]["fraction"] < 1


def test_cli_bad_file_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    src = default_system_path().read_text().replace("gain = 0.1 ", "gain = -0.1 ")
    bad.write_text(src)
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"{bad}: control.gain: must be > 0" in err
    assert "Traceback" not in err


def test_cli_missing_file(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope.toml")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_cli_not_toml(tmp_path, capsys):
    bad = tmp_path / "x.toml"
    bad.write_text("this is = = not toml")
    assert main(["report", str(bad)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_cli_usage_errors_exit_2_without_traceback(capsys):
    assert main(["report", "--samples", "0"]) == 2
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "No such command" in err


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    from toolkit.io import atomic_path, write_text_atomic

    dest = tmp_path / "out.json"
    write_text_atomic(dest, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(dest) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert dest.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
