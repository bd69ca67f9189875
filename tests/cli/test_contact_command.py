"""`taskfn contact`: the contact phase of a design, one verdict, exit 0 / 1 / 2."""

import json

import pytest

from toolkit.cli import main
from toolkit.spec.system_file import default_system_path


def test_contact_on_the_shipped_system_fails_fig9s_envelope(capsys, tmp_path):
    # B = 500 N·s/m: friction and the torque loop hold the peg on the top face (DART: large-error 0/5)
    rc = main(["contact", "--grid", "3,2,2", "--plot", str(tmp_path / "region.png"), "-o", str(tmp_path / "c.json")])
    out = capsys.readouterr().out
    assert rc == 1
    assert "FAILS" in out and "blocked" in out
    assert "[N]" in out and "[mm]" in out          # units survive the table's markup
    assert max(len(line) for line in out.splitlines()) <= 80
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["ok"] is False
    face = rep["pairs"]["insertion"]["face"]
    assert face["slides_in"] is False and face["x_rest_min_mm"] > face["lead_in_mm"]
    assert (tmp_path / "region.png").stat().st_size > 10_000


def test_contact_of_a_soft_design_inserts_from_an_untilted_envelope(capsys, tmp_path):
    # the same system with B = 150 N·s/m, a well-lubricated work piece (μ = 0.05) and a 0.8 N force dead-zone:
    # the face's friction stays below it and the push passes the chamfer's corner (at μ = 0.3 no dead-zone
    # does both, docs/contact.md); from untilted starts every start inserts; at λ = 0.1 the impact bound
    # (k_max = 4·10⁵ N/m, m_n = 1.5) exceeds F_max = 20 N
    text = default_system_path().read_text().replace("force_Ns_per_m = 500.0", "force_Ns_per_m = 150.0")
    text = text.replace("force_N = 2.0, torque_Nm = 0.2 }", "force_N = 0.8, torque_Nm = 0.2 }")
    text = text.replace("friction = 0.3 ", "friction = 0.05 ")
    f = tmp_path / "soft.toml"
    f.write_text(text)
    rc = main(["contact", str(f), "--grid", "3,2,1", "--envelope", "40,85,0", "--json"])
    rep = json.loads(capsys.readouterr().out)
    ins = rep["pairs"]["insertion"]
    assert ins["face"]["slides_in"] is True
    assert "face" in {p["route"] for p in ins["region"]} <= {"direct", "face"}   # worst normal tilt: off-axis landings
    assert ins["verdict"]["value"] == ins["verdict"]["bound"] == 6
    assert ins["verdict"]["force_margin_N"] < 0 and ins["verdict"]["note"].startswith("peak force")
    assert "> F_max 20 N" in ins["verdict"]["note"] and ins["verdict"]["margin"] == 0
    assert rc == 1
    # a design file stating a force bound above the impact the analysis predicts: the verdict holds, exit 0
    from toolkit.spec.design_file import load_design, save_design

    d = load_design(f)
    g = tmp_path / "soft_design.toml"
    peak = ins["verdict"]["peak_force_N"]
    save_design(d.replace(assumptions={**d.assumptions, "max_contact_force_N": 1.1 * peak}), g)
    assert main(["contact", str(g), "--grid", "3,2,1", "--envelope", "40,85,0"]) == 0
    assert "INSERTS" in capsys.readouterr().out


@pytest.mark.parametrize("args, needle", [
    (["--envelope", "40,85"], "--envelope must be LATERAL_MM,HEIGHT_MM,TILT_DEG"),
    (["--grid", "3,0,2"], "--grid must be three integers ≥ 1"),
])
def test_contact_bad_options_are_one_line_errors(args, needle, capsys):
    assert main(["contact", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
