"""`taskfn tune` and `taskfn check` end to end on the default system (small sample sets)."""

import json
import re

import numpy as np
import pytest

from toolkit.cli import main
from toolkit.errors import InputError
from toolkit.spec.design_file import load_design, save_design
from toolkit.spec.system_file import default_system_path, load_system
from toolkit.study.tune import TuneOptions, check, tune

SMALL = TuneOptions(samples=32, worst_cases=1, lyapunov_samples=0)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    rc = main(["tune", "-o", str(d) + "/", "--samples", "32", "--worst-cases", "1", "--lyapunov-samples", "0",
               "--json-file", str(d / "tables.json")])
    assert rc == 0
    return d


@pytest.mark.slow
def test_tune_writes_a_design_whose_gains_carry_bound_and_margin(tuned):
    d = load_design(tuned / "design.toml")
    v = d.verdicts
    # λ, κ, B and dead-zone each with the bound it satisfies and the margin it leaves
    assert v["gain"]["value"] == d.gain and v["gain"]["bound"] > d.gain
    assert v["gain"]["margin"] == pytest.approx(v["gain"]["bound"] - d.gain)
    for c in d.weights:
        assert sum(d.weights[c].values()) == pytest.approx(1.0, abs=1e-9)
        assert v[f"positivity_{c}"]["holds"] and v[f"positivity_{c}"]["margin"] >= 0.0
        assert v[f"sampled_{c}"]["value"] < 1.0
    assert v["damping_wrist"]["value"] == pytest.approx(d.damping["wrist"][:3].min())
    assert v["damping_wrist"]["margin"] >= 0.0
    # the dead-zone window (a claim against the work piece's μ), from the window the tables record
    dzv = v["dead_zone_wrist"]
    tab = json.loads((tuned / "tables.json").read_text())["friction"]["wrist"]
    win = tab["window"]
    assert dzv["kind"] == "claim" and dzv["bound"] == pytest.approx(0.3) and dzv["value"] == pytest.approx(win["mu_limit"])
    # the default's μ range reaches 0.45, above μ*_best = 0.218 where the window closes for every design: the
    # entrance rule, the lateral dead-zone at the 3σ noise floor (0.6 N) and the axial one the push that slides
    # the tip's corner off the chamfer, 2 (1 + aμ) / (1 − 2aμ) δ_t at μ = 0.45, a = √(2/3) (at least P₀)
    N0, P0 = win["free_face_force_N"], win["free_push_N"]
    a, mu_max = np.sqrt(2 / 3), 0.45
    assert tab["dead_zone_rule_name"] == "entrance"
    dt, dn = 3 * 0.2, max(2 * (1 + a * mu_max) / (1 - 2 * a * mu_max) * 3 * 0.2, P0)
    assert d.dead_zone["wrist"][:3] == pytest.approx([dt, dt, dn])
    # the impact bound takes that axial dead-zone from the start: the quasi-static force is held at it and the
    # impact force stays at F_max / force_margin = 16 N
    assert v["contact_static_insertion"]["value"] == pytest.approx(dn, rel=1e-9)
    assert v["contact_impact_insertion"]["holds"] and v["contact_impact_insertion"]["value"] <= 16.0 * (1 + 1e-6)
    # the torque dead-zone answers a lateral force at the tip at the force dead-zone's level (δ_r = r·δ_f); the
    # one that would keep the face's moment out up to the lateral dead-zone's own friction limit is recorded,
    # and the claim's value is the smallest of the three limits (the face's moment: below 0)
    wp = load_system().force_sensors["wrist"].contact.work_piece
    assert d.dead_zone["wrist"][3:] == pytest.approx(wp.tip_offset * dt)
    N = max(N0, dn)                                  # the face's force, held at least at the axial dead-zone
    mu_f = dt / (1.25 * N)
    rho = wp.peg_side / np.sqrt(2)
    assert tab["torque_dead_zone_face_Nm"] == pytest.approx((rho + wp.tip_offset * mu_f) * N)
    face_moment = (d.dead_zone["wrist"][3] / N - rho) / wp.tip_offset
    assert dzv["value"] == pytest.approx(max(0.0, min(mu_f, face_moment)))
    assert dzv["holds"] == (dzv["value"] >= 0.3)
    # the default system has a contact task: a fixed λ, no adaptive law (it slowed the DART insertions)
    assert d.adaptive is None and "gain_adaptive" not in v
    assert d.provenance["system_sha256"] == load_system().source_sha256
    for png in ("spectral_radius", "convergence", "force_region_wrist", "friction_wrist"):
        assert (tuned / f"{png}.png").stat().st_size > 10_000
    tables = json.loads((tuned / "tables.json").read_text())
    # every required condition also holds on the independent sample (the contact claim is reported, not required)
    required = [k for k, x in v.items() if x.get("kind") == "required"]
    assert required and all(tables["validation"][k]["holds"] for k in required)
    assert v["insertion_insertion"]["kind"] == "claim"


@pytest.mark.slow
def test_design_and_verdict_tables_fit_80_columns(tuned):
    # at 80 columns (a pipe, COLUMNS=80): no line longer, no unit or number cut to '…' (were 118 columns wide)
    from rich.console import Console

    from toolkit.cli.cmd_tune import design_table, verdict_table

    d = load_design(tuned / "design.toml")
    con = Console(width=80, record=True)
    con.print(design_table(d))
    con.print(verdict_table(d.verdicts, "Verdicts"))
    text = con.export_text()
    assert max(len(line.rstrip()) for line in text.splitlines()) <= 80 and "…" not in text
    assert all(name in text for name in d.verdicts)        # every verdict's name whole, never folded
    assert "N·s/m" in text and "starts" in text and f"right={d.weights['insertion']['right']:.4g}" in text


@pytest.mark.slow
def test_check_accepts_the_tuned_design(tuned, capsys):
    capsys.readouterr()
    assert main(["check", str(tuned / "design.toml")]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("PASS  every required condition of the design holds (")


@pytest.mark.slow
def test_contact_and_check_judge_the_insertion_claim_on_the_same_set(tuned):
    # `taskfn contact` and `taskfn check` of one design: the same calibration errors (samples + worst cases), so
    # the same count of starts that insert
    from toolkit.study import check as check_module
    from toolkit.study import samples
    from toolkit.study.contact import insertion_study

    d = load_design(tuned / "design.toml")
    seen, original = [], samples.design_set

    def spy(*a, **k):
        seen.append(original(*a, **k))
        return seen[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(check_module, "design_set", spy)
        rep = check(d)
        mp.setattr(samples, "design_set", spy)
        con = insertion_study(d)
    assert len(seen) == 2 and np.array_equal(seen[0], seen[1])   # the very same calibration errors
    assert con["samples"] == rep["samples"] == len(seen[0]) > 33     # nominal + 32 samples + the worst cases
    ins, cv = rep["verdicts"]["insertion_insertion"], con["pairs"]["insertion"]["verdict"]
    assert (cv["value"], cv["bound"], cv["holds"]) == (ins["value"], ins["bound"], ins["holds"])


@pytest.mark.slow
def test_check_says_its_verdict_on_stdout_with_the_comparison(capsys):
    # the shipped system file's hand-set design: one required condition fails (the impact bound), named with the
    # comparison it needs, and the summary line names the claims that are not certified; both on stdout
    capsys.readouterr()
    assert main(["check", str(default_system_path())]) == 1
    cap = capsys.readouterr()
    lines = cap.out.strip().splitlines()
    assert lines[-2].startswith("FAIL  contact_impact_insertion: F_imp") and "needs ≤ 20 N" in lines[-2]
    assert lines[-1].startswith("FAIL  1 of 8 required conditions of the design fails: contact_impact_insertion; "
                                "not certified (claims, reported only): dead_zone_wrist, insertion_insertion")
    assert " ≤ 20 " in cap.out and "< 1 " in cap.out and "≥ 1e-09" in cap.out and "est. " in cap.out   # the table
    assert "FAIL" not in cap.err and "checking 'cover'" in cap.err and "checking" not in cap.out    # progress: stderr
    # with --json, stdout is the JSON alone and the verdict lines go to stderr; no file: the shipped system file
    assert main(["check", "--json"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["failed"] == ["contact_impact_insertion"]
    assert cap.err.strip().splitlines()[-1].startswith("FAIL  1 of 8 required conditions")


def _edit(path, out, pattern, repl):
    t = path.read_text()
    t2, n = re.subn(pattern, repl, t, count=1, flags=re.S)
    assert n == 1
    out.write_text(t2)
    return out


@pytest.mark.slow
def test_check_rejects_gain_above_the_sampled_data_limit(tuned, capsys):
    lam_max = load_design(tuned / "design.toml").verdicts["gain"]["bound"]
    p = _edit(tuned / "design.toml", tuned / "unsafe_gain.toml", r"\[control\]\ngain = [0-9.e+-]+",
              f"[control]\ngain = {1.2 * lam_max}")
    assert main(["check", str(p)]) == 1
    out = capsys.readouterr().out
    assert "FAIL  gain: λ < λ_max" in out and "needs < " in out
    assert "FAIL  " in out.splitlines()[-1] and "gain" in out.splitlines()[-1]   # the summary is the last line


@pytest.mark.slow
def test_check_rejects_damping_below_the_safe_damping(tuned, capsys):
    d = load_design(tuned / "design.toml")
    b = 0.5 * d.verdicts["damping_wrist"]["bound"]
    p = _edit(tuned / "design.toml", tuned / "unsafe_b.toml", r"damping = \[[^\]]*\]",
              f"damping = [{b}, {b}, {b}, 1.0, 1.0, 1.0]")
    assert main(["check", str(p)]) == 1
    assert "FAIL  damping_wrist" in capsys.readouterr().out


@pytest.mark.slow
def test_check_rejects_kappa_not_summing_to_one(tuned, capsys):
    p = _edit(tuned / "design.toml", tuned / "bad_kappa.toml", r"(\[combinations\.cover\]\nleft = )[0-9.e+-]+", r"\g<1>0.05")
    assert main(["check", str(p)]) == 2
    assert "combinations.cover" in capsys.readouterr().err


@pytest.mark.slow
def test_check_of_the_plain_system_file_fails_the_impact_and_its_dead_zone_claim():
    # the shipped system: B = 500 N·s/m pushes N_face ≈ 19 N on the top face, so the 2 N dead-zone is below
    # 1.25·μ·N_face (friction drives the force loop: the dead_zone claim fails) and the peg rests on the face (the
    # insertion region misses Fig. 9's envelope, as the DART large-error scenario shows); λ = 0.1 is far below
    # the limit
    rep = check(load_design(default_system_path()))
    assert rep["verdicts"]["gain"]["holds"]
    assert rep["verdicts"]["damping_wrist"]["holds"]
    # and its λ = 0.1 with κ = 0.5/0.5, B = 500 N·s/m: the impact bound F_qs(e_a) + k_max v_a t_r exceeds 20 N
    # (the bound is conservative: the DART insertion measured ≈ 15 N peaks, docs/tuning.md §3b)
    assert rep["failed"] == ["contact_impact_insertion"]
    # the 2 N dead-zone against N_face ≈ 19 N: friction drives the force loop on the face above μ ≈ 0.09
    dz = rep["verdicts"]["dead_zone_wrist"]
    assert dz["kind"] == "claim" and not dz["holds"] and dz["value"] < 0.1
    assert rep["verdicts"]["contact_static_insertion"]["holds"]
    ins = rep["verdicts"]["insertion_insertion"]
    assert ins["kind"] == "claim" and not ins["holds"] and "blocked" in ins["note"]


def test_tune_rejects_unknown_options():
    # unknown options cannot be built: the dataclass has no such field; from a mapping it is an InputError
    with pytest.raises(TypeError, match="bogus"):
        TuneOptions(bogus=1)
    with pytest.raises(InputError, match=r"unknown options \['bogus'\]"):
        TuneOptions.from_mapping({"samples": 8, "bogus": 1})
    with pytest.raises(TypeError):
        tune(load_system(), bogus=1)
    with pytest.raises(ValueError, match="TuneOptions"):
        tune(load_system(), {"samples": 8})


def test_tune_flags_are_validated_by_the_library(capsys):
    # the CLI passes its flags to TuneOptions: the library's one-line message, exit code 2, no traceback
    assert main(["tune", "-o", "unused.toml", "--gain-margin", "0.5"]) == 2
    assert "gain_margin must be ≥ 1, got 0.5" in capsys.readouterr().err


@pytest.mark.slow
def test_library_tune_and_check_agree(tmp_path):
    res = tune(load_system(), SMALL)
    p = save_design(res.design, tmp_path / "d.toml")
    rep = check(load_design(p))
    assert rep["ok"]
    assert rep["verdicts"]["gain"]["bound"] == pytest.approx(res.design.verdicts["gain"]["bound"], rel=0.05)


@pytest.mark.slow
def test_check_notices_an_edited_system_section(tuned):
    import tomllib

    from toolkit.spec.design_file import parse_design

    doc = tomllib.loads((tuned / "design.toml").read_text())
    assert check(parse_design(doc))["verdicts"]["provenance"]["holds"]
    doc["system"]["cameras"]["left"]["pixel_noise_px"] = 0.5
    rep = check(parse_design(doc))
    assert not rep["verdicts"]["provenance"]["holds"]
    assert rep["ok"]          # information only: the conditions are re-verified on the edited system


@pytest.mark.slow
def test_tune_with_the_default_options_writes_a_design(tmp_path, capsys):
    # the default path, Lyapunov certificates included (8 worst samples): a failing SDP solver is a verdict,
    # never a traceback, and the rest of the design is written
    out = tmp_path / "default"
    assert main(["tune", "-o", str(out) + "/"]) == 0
    d = load_design(out / "design.toml")
    assert d.assumptions["samples"] == 256 and d.assumptions["worst_cases"] == 8
    for c in d.weights:
        v = d.verdicts[f"lyapunov_{c}"]
        assert v["kind"] == "certificate"
        assert v["holds"] or v["note"] == "not found" or v["note"].startswith("lyapunov: not certified (solver failed: ")
    # the design states Fig. 9's approach envelope and its contact-phase claim (docs/contact.md: with μ up to
    # 0.45 the face and the entrance conditions exclude each other, so the claim does not hold on the box)
    assert d.assumptions["approach_envelope"] == {"lateral_mm": 40.0, "height_mm": 85.0, "tilt_deg": 6.0}
    ins = d.verdicts["insertion_insertion"]
    assert ins["kind"] == "claim" and ins["value"] <= ins["bound"] and "starts insert" in ins["note"]
    # the dead-zone claim on the box: the entrance rule keeps the chamfer's corner up to μ_max = 0.45 and gives up
    # the face: its friction drives the force loop from μ = 0.6 N / (1.25 · 6.19 N) = 0.078, and with
    # δ_r = r·δ_f = 0.06 N·m its moment drives the torque loop at any μ (docs/contact.md)
    dzv = d.verdicts["dead_zone_wrist"]
    assert not dzv["holds"] and dzv["value"] == 0.0
    assert "face friction 0.0776, face moment -0.115, entrance 0.45" in dzv["note"]
    # the insertion region is the direct landings: some of the envelope's starts insert
    assert 0 < ins["value"] < ins["bound"]
    said = capsys.readouterr().out.strip().splitlines()
    assert said[-1].startswith("PASS  every required condition of the design holds (")   # tune's last line
    rc = main(["check", str(out / "design.toml")])
    err = capsys.readouterr().err
    assert rc == 0, err


@pytest.mark.slow
def test_tune_keeps_one_threshold_when_the_entrance_needs_more_than_the_force_bound(tmp_path, capsys):
    """μ = 0.39 (μ_max 0.585): the entrance needs a push of E(0.585)·0.6 N ≈ 40 N, above F_max / 1.25 = 16 N; μ = 0.45
    (μ_max 0.675): the corner locks whatever the push. Both tune (exit 0) with one threshold and say the
    entrance does not hold, instead of driving λ to 0."""
    from toolkit.spec.system_file import default_system_path

    text = default_system_path().read_text()
    for mu, why in ((0.39, "needs an axial push of"), (0.45, "locks the tip's corner")):
        src = tmp_path / f"mu{mu}.toml"
        src.write_text(text.replace("friction = 0.3  ", f"friction = {mu}  ", 1))
        out = tmp_path / f"t{mu}"
        capsys.readouterr()
        assert main(["tune", str(src), "-o", str(out) + "/", "--samples", "16", "--worst-cases", "1",
                     "--lyapunov-samples", "0", "--json-file", str(out / "t.json")]) == 0
        cap = capsys.readouterr()
        said = " ".join((cap.out + cap.err).split())          # the progress lines, unwrapped
        assert why in said and "the entrance does not hold" in said
        tab = json.loads((out / "t.json").read_text())["friction"]["wrist"]
        dz = load_design(out / "design.toml").dead_zone["wrist"]
        assert tab["dead_zone_rule_name"] == "single-fallback" and dz[0] == dz[1] == dz[2]
