"""sims.claims: per-episode outcomes and the verdict on each claim of a design.

Unit tests on result dicts written by hand with the fields of
:meth:`sims.loop.Episode.result` (no DART), and one run of the real command
``taskfn simulate --scenario refute --short`` (about 15-30 s of DART on one core).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from sims import claims
from sims.claims import Context, episode_outcome, judge, overall
from sims.design import load_sim_design
from sims.loop import EpisodeConfig
from sims.scenarios import build_jobs, summarize
from toolkit.errors import InputError

VISION_PERIOD = 0.08  # [s], the default system's


def _result(status="failure", reason="timeout", *, t_end=20.0, gain=0.1, e0=39.0, rate=None, e_final=None,
            trace=True, plateau_from=None, **kw):
    """A position-task result with a max pixel error ``e0·exp(−rate t)`` (flat from ``plateau_from``)."""
    r = {"status": status, "reason": reason, "detail": kw.pop("detail", None), "t_end": t_end,
         "t_fail": t_end if status == "failure" else None, "seed": 0, "gain": gain, "adaptive_gain": None,
         "weights": {"left": 0.5, "right": 0.5}, "initial_pixel_error": e0, "events": []}
    rate = gain if rate is None else rate
    t = np.arange(0.0, t_end, VISION_PERIOD)
    e = e0 * np.exp(-rate * (np.minimum(t, plateau_from) if plateau_from is not None else t))
    last = float(e[-1]) if e_final is None else e_final
    r["final_pixel_error"] = {"left": last, "right": 0.6 * last}
    if trace:
        r["traces"] = {"vision_t": t, "pixel_error_left": e, "pixel_error_right": 0.6 * e}
    r.update(kw)
    return r


def _cfg(t_max=20.0, gain=0.1, task="position"):
    return EpisodeConfig(combination="cover", t_max=t_max, gain=gain, task=task)


# ---------------------------------------------------------------- episodes
def test_success_supports_and_diverged_refutes():
    assert episode_outcome(_result("success", "converged", t_end=4.0), _cfg())[0] == "supports"
    out, why = episode_outcome(_result(reason="diverged", t_end=1.5, gain=40.0, detail="pose error 74 mm, 5°"),
                               _cfg(gain=40.0))
    assert out == "refutes"
    assert "diverged at 1.5 s" in why and "74 mm" in why
    for concerns in ("stability", "convergence", "insertion"):
        assert episode_outcome(_result(reason="nan"), _cfg(), concerns)[0] == "refutes"


def test_short_timeout_at_lambda_01_is_undecided():
    """λ = 0.1 s⁻¹ from 39 px: ln(39)/0.1 = 36.6 s to 1 px > t_max 20 s, error still falling."""
    for trace in (True, False):
        out, why = episode_outcome(_result(trace=trace), _cfg())
        assert out == "undecided", why
        assert "too short" in why and "37 s" in why and "t_max 20 s" in why


def test_timeout_with_the_error_stopped_refutes_convergence_not_stability():
    r = _result(t_end=60.0, plateau_from=20.0)  # flat at 39·e⁻² ≈ 5.3 px over the last 40 s
    out, why = episode_outcome(r, _cfg(t_max=60.0))
    assert out == "refutes" and "stopped decreasing" in why
    assert episode_outcome(r, _cfg(t_max=60.0), "stability")[0] == "undecided"


def test_a_timeout_is_judged_on_the_progress_trace_when_its_traces_are_not_kept():
    """sims.loop keeps ``progress`` (tip at 1 Hz, pixel errors) for every episode: without ``traces`` the
    plateau is still seen (and the first/last pixel errors alone would read a fall)."""
    r = _result(t_end=60.0, plateau_from=20.0)
    r["progress"] = r.pop("traces")
    out, why = episode_outcome(r, _cfg(t_max=60.0))
    assert out == "refutes" and "stopped decreasing" in why
    r.pop("progress")
    assert episode_outcome(r, _cfg(t_max=60.0))[0] != "refutes"


def test_timeout_still_falling_but_slower_than_lambda_is_undecided():
    """λ = 1 predicts 1 px after 3.7 s; the error falls at 0.1 s⁻¹: slower, not a disagreement."""
    out, why = episode_outcome(_result(gain=1.0, rate=0.1), _cfg(gain=1.0))
    assert out == "undecided" and "slower" in why


def test_timeout_too_short_to_see_a_fall_is_undecided():
    """0.3 s at λ = 0.1: the expected fall over the window (≈ 1 %) is below the 5 % the test resolves."""
    r = _result(t_end=0.3, trace=False, e_final=39.0)
    out, why = episode_outcome(r, _cfg(t_max=0.3))
    assert out == "undecided" and "too short" in why


def test_the_rate_a_caller_passes_replaces_lambda_kappa():
    """A rate of 0 (the analysis: no positive eigenvalue) never refutes a timeout."""
    r = _result(t_end=60.0, plateau_from=20.0)
    assert episode_outcome(r, _cfg(t_max=60.0), rate=0.0)[0] == "undecided"


def test_lost_target_is_outside_the_assumptions_and_jam_concerns_insertion():
    out, why = episode_outcome(_result(reason="lost_target", t_end=8.3), _cfg())
    assert out == "undecided" and "targets visible" in why
    jam = _result(reason="jam", detail="peg stuck at 0.4 mm depth with 8 N for 10 s")
    assert episode_outcome(jam, _cfg(task="insertion"))[0] == "refutes"  # default concern: insertion
    assert episode_outcome(jam, _cfg(task="insertion"), "stability")[0] == "undecided"
    assert episode_outcome(_result(reason="local_minimum"), _cfg())[0] == "refutes"


def test_insertion_timeout_with_the_image_converged_refutes_the_insertion_only():
    r = _result(image_converged=True, final_depth_mm=-0.5)
    assert episode_outcome(r, _cfg(task="insertion"))[0] == "refutes"
    assert episode_outcome(r, _cfg(task="insertion"), "stability")[0] == "supports"


def test_insertion_timeout_with_the_peg_still_moving_is_undecided():
    """In contact the image error may grow while the force loop slides the peg in (the short
    insertion run: 82 → 103 px over the last 5 s, the peg 0.2 mm deeper): too short, not a jam."""
    t = np.arange(0.0, 20.0, 0.01)
    for deeper, expected in ((0.2e-3, "undecided"), (0.0, "refutes")):
        r = _result(gain=0.1, e0=19.0, rate=-0.1, weights={"right": 0.5, "ati": 0.5})
        r["final_pixel_error"] = {"right": r["final_pixel_error"]["left"]}
        r["traces"] = {"vision_t": r["traces"]["vision_t"], "pixel_error_right": r["traces"]["pixel_error_left"],
                       "t": t, "tip": np.column_stack([np.full_like(t, -5e-3), np.full_like(t, 1e-3),
                                                       np.clip(t - 15.0, 0.0, None) / 5.0 * deeper])}
        out, why = episode_outcome(r, _cfg(task="insertion"))
        assert out == expected, why
    assert "peg not moving" in why


def test_unknown_kind_of_claim_is_rejected():
    with pytest.raises(InputError, match="kind of claim"):
        episode_outcome(_result(), _cfg(), "speed")


# ---------------------------------------------------------------- claims
def _jobs(*items):
    """``[(label, result), …]`` → jobs and results (position task unless the label says insertion)."""
    jobs, results = [], []
    for i, (label, r) in enumerate(items):
        task = "insertion" if label.startswith("combined") or label == "vision" else "position"
        jobs.append((label, EpisodeConfig(combination="cover", seed=i, t_max=r["t_end"], task=task), False))
        results.append({**r, "seed": i})
    return jobs, results


def _design(**assumptions):
    return SimpleNamespace(design=SimpleNamespace(assumptions=assumptions), source="stub.toml")


def _verdicts(cs):
    return {c["claim"]: c["verdict"] for c in cs}


def test_cover_stable_over_the_box():
    ok = _result("success", "converged", t_end=5.0)
    jobs, res = _jobs(("D1/one", _result(reason="diverged")), ("D1/two", ok), ("D2/two", ok))
    cs = judge("cover", _design(), jobs, res, {})
    assert [c["claim"] for c in cs] == ["stable over the box"]  # one camera vs two is information
    assert cs[0]["verdict"] == "CONFIRMED" and cs[0]["detail"].startswith("2/2 converged")
    jobs, res = _jobs(("D1/two", ok), ("D2/two", _result())) # λ = 0.1, 20 s: too short
    assert judge("cover", _design(), jobs, res, {})[0]["verdict"] == "UNDECIDED"
    jobs, res = _jobs(("D1/two", ok), ("D2/two", _result(reason="diverged")), ("D3/two", _result()))
    c = judge("cover", _design(), jobs, res, {})[0]
    assert c["verdict"] == "REFUTED" and "1 refute" in c["detail"] and "1 undecided" in c["detail"]


def _ins(status="success", reason="inserted", force=3.0, **kw):
    return _result(status, reason, t_end=30.0, peak_force_10ms_N=force, peak_force_N=3 * force,
                   initial_translation_mm=35.0, initial_rotation_deg=0.0, **kw)


def test_insertion_claims_and_the_force_bound():
    jobs, res = _jobs(("vision", _ins(force=40.0)), ("combined", _ins()), ("combined", _ins(force=4.0)))
    cs = judge("insertion", _design(max_contact_force_N=20.0), jobs, res, {})
    assert _verdicts(cs) == {"stable": "CONFIRMED", "inserts": "CONFIRMED", "force ≤ F_max": "CONFIRMED"}
    force = cs[-1]
    assert force["peak_N"] == 4.0 and "4.0 N ≤ 20 N" in force["detail"]  # the vision variant is not the design
    assert overall(cs) == "CONFIRMED"
    # a jam refutes the insertion, not stability; a force above the bound refutes the bound
    jobs, res = _jobs(("combined", _ins("failure", "jam", force=25.0, detail="peg stuck")), ("combined", _ins()))
    cs = judge("insertion", _design(max_contact_force_N=20.0), jobs, res, {})
    assert _verdicts(cs) == {"stable": "UNDECIDED", "inserts": "REFUTED", "force ≤ F_max": "REFUTED"}
    assert overall(cs) == "REFUTED"
    # a system file states no bound
    f = judge("insertion", _design(), jobs, res, {})[-1]
    assert f["verdict"] == "UNDECIDED" and "states no force bound" in f["detail"]


def test_large_error_needs_four_out_of_five():
    jam = _ins("failure", "jam", detail="peg stuck")
    five = [("combined", _ins())] * 4 + [("combined", jam)]
    c = judge("large-error", _design(), *_jobs(*five), {})[0]
    assert c["verdict"] == "CONFIRMED" and c["detail"].startswith("4/5 inserted (80% vs ≥ 80%)")
    assert "1 jam" in c["detail"] and c["threshold"] == 0.8
    three = [("combined", _ins())] * 3 + [("combined", jam)] * 2
    assert judge("large-error", _design(), *_jobs(*three), {})[0]["verdict"] == "REFUTED"
    # 3 inserted + 1 undecided could still reach 4/5: undecided
    maybe = [("combined", _ins())] * 3 + [("combined", jam), ("combined", _ins("failure", "lost_target"))]
    assert judge("large-error", _design(), *_jobs(*maybe), {})[0]["verdict"] == "UNDECIDED"


def test_large_error_of_a_design_that_does_not_claim_figure_9():
    """A design whose insertion_<c> verdict says fewer than 4/5 of Fig. 9's starts insert claims the opposite:
    fewer than 4/5 insert (CONFIRMED by 0/5, REFUTED by 4/5, UNDECIDED while the undecided could reach 4/5);
    each inserting episode refutes it. A verdict that fails with ≥ 4/5 of its starts inserting (one start, or
    the force alone), an envelope's campaign and a system file (no verdicts) keep the positive claim."""
    jam = _ins("failure", "jam", detail="peg stuck")
    d = _design()
    d.design.verdicts = {"insertion_cover": {"holds": False, "value": 17.0, "bound": 135.0, "unit": "starts"}}
    c = judge("large-error", d, *_jobs(*[("combined", jam)] * 5), {})[0]
    assert c["verdict"] == "CONFIRMED" and c["claim"].startswith("does not insert from Fig. 9's envelope")
    assert "insertion_cover" in c["claim"] and "17/135 starts" in c["statement"]
    assert "(0% vs < 80%)" in c["detail"] and {x["outcome"] for x in c["episodes"]} == {"supports"}
    four = [("combined", _ins())] * 4 + [("combined", jam)]
    assert judge("large-error", d, *_jobs(*four), {})[0]["verdict"] == "REFUTED"
    maybe = [("combined", _ins())] * 3 + [("combined", jam), ("combined", _ins("failure", "lost_target"))]
    assert judge("large-error", d, *_jobs(*maybe), {})[0]["verdict"] == "UNDECIDED"
    c = judge("large-error", d, *_jobs(*four), {})[0]
    assert [x["outcome"] for x in c["episodes"]] == ["refutes"] * 4 + ["supports"]
    env = {"lateral_mm": 4.0, "height_mm": 85.0, "tilt_deg": 0.6, "source": "the design's envelope_<c> verdict"}
    c = judge("large-error", d, *_jobs(*four), {"envelope": env})[0]   # from an envelope: the positive claim
    assert c["verdict"] == "CONFIRMED" and c["claim"].startswith("inserts from the envelope")
    for v in ({"holds": True}, {"holds": False, "value": 134.0, "bound": 135.0},     # claims it / one start fails
              {"holds": False, "value": 135.0, "bound": 135.0}):                      # the force alone fails
        d.design.verdicts["insertion_cover"] = {**v, "unit": "starts"}
        c = judge("large-error", d, *_jobs(*four), {})[0]
        assert c["verdict"] == "CONFIRMED" and c["claim"] == "inserts from Fig. 9's envelope", v
    c = judge("large-error", _design(), *_jobs(*[("combined", jam)] * 5), {})[0]     # a system file: no verdicts
    assert c["verdict"] == "REFUTED" and c["claim"] == "inserts from Fig. 9's envelope"


def _row(variant, outcome, stable, reason="r"):
    decided = outcome != "undecided"
    return {"variant": variant, "seed": 0, "outcome": outcome, "outcome_reason": reason, "stable_eig": stable,
            "agree_eig": ((outcome == "supports") == stable) if decided else None}


def test_refute_agreement_counts_decided_episodes_only():
    rows = [_row("gain=0.1", "undecided", True, "timeout, too short: …"), _row("gain=5", "supports", True),
            _row("gain=40", "refutes", False)]
    c = judge("refute", _design(), [], [], {"refutation": rows})[0]
    assert c["verdict"] == "CONFIRMED" and c["detail"].startswith("2/2 decided episodes agree")
    assert "1 undecided: 1 timeout, too short (gain=0.1)" in c["detail"]
    rows.append(_row("yaw=100", "supports", False))
    c = judge("refute", _design(), [], [], {"refutation": rows})[0]
    assert c["verdict"] == "REFUTED" and "disagrees: yaw=100" in c["detail"]
    c = judge("refute", _design(), [], [], {"refutation": rows[:1]})[0]
    assert c["verdict"] == "UNDECIDED"


def test_summarize_refute_marks_the_short_lambda_01_episode_undecided():
    """summarize's refute rows on hand-written results of the short scenario's jobs (no DART)."""
    d = load_sim_design()
    jobs = build_jobs("refute", d, 1, short=True)
    by = {"gain=0.1": _result(), "gain=5": _result("success", "converged", t_end=0.6, gain=5.0),
          "gain=40": _result(reason="diverged", t_end=1.5, gain=40.0),
          "yaw=0": _result("success", "converged", t_end=4.1, gain=1.0),
          "yaw=100": _result(reason="lost_target", t_end=8.3, gain=1.0)}
    res = [by[label] for label, _, _ in jobs]
    s = summarize("refute", d, jobs, res)
    rows = {x["variant"]: x for x in s["refutation"]}
    assert rows["gain=0.1"]["outcome"] == "undecided" and rows["gain=0.1"]["agree_eig"] is None
    assert rows["gain=40"]["outcome"] == "refutes" and rows["gain=40"]["agree_eig"] is True
    assert (s["decided"], s["undecided"]) == (3, 2)
    assert s["agreement_rate_eig"] == 1.0 and s["agreement_rate_sufficient"] == 1.0
    assert overall(judge("refute", d, jobs, res, s)) == "CONFIRMED"


def test_extra_and_registered_claim_functions():
    def region(ctx):
        return claims.claim("insertion region", "stub", "UNDECIDED", f"{len(ctx.results)} episodes")

    jobs, res = _jobs(("combined", _ins()))
    cs = judge("insertion", _design(max_contact_force_N=20.0), jobs, res, {}, extra=[region])
    assert cs[-1] == {"claim": "insertion region", "statement": "stub", "verdict": "UNDECIDED",
                      "detail": "1 episodes"}
    assert overall(cs) == "UNDECIDED"
    before = list(claims.CLAIMS["insertion"])
    try:
        claims.register("insertion")(lambda ctx: None)  # None: not tested by this run
        assert len(judge("insertion", _design(), jobs, res, {})) == 3
    finally:
        claims.CLAIMS["insertion"] = before
    assert overall([]) == "UNDECIDED"


# ---------------------------------------------------------------- the command
def test_cli_refute_short_no_false_disagreement_and_exit_code(tmp_path):
    env = {**os.environ, "COLUMNS": "80", "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, "-m", "toolkit", "simulate", "--scenario", "refute", "--short",
                        "-o", str(tmp_path)], capture_output=True, text=True, env=env)
    assert p.returncode in (0, 1), p.stderr
    lines = p.stdout.splitlines()
    assert all(len(line) <= 80 for line in lines), [line for line in lines if len(line) > 80]
    m = json.loads((tmp_path / "refute_metrics.json").read_text())
    decided = [x for x in m["refutation"] if x["outcome"] != "undecided"]
    assert decided and all(x["agree_eig"] for x in decided), m["refutation"]
    rows = {x["variant"]: x for x in m["refutation"]}
    assert rows["gain=0.1"]["outcome"] == "undecided"  # 20 s cannot converge at λ = 0.1: not a disagreement
    assert m["verdict"] == overall(m["claims"])
    assert lines[-1].startswith(f"verdict: {m['verdict']}")
    assert any(line.startswith(f"{c['verdict']:10s} {c['claim']}:") for c in m["claims"] for line in lines)
    assert p.returncode == (0 if m["verdict"] == "CONFIRMED" else 1)
    assert "1 timeout" in p.stdout and "1 diverged" in p.stdout  # failure reasons in the table


def test_insertion_region_claim_compares_each_start_with_the_analysis():
    from sims.claims import insertion_region_agrees
    from sims.design import load_sim_design
    from sims.scenarios import build_jobs

    d = load_sim_design()                     # B = 500 N·s/m: the analysis predicts "blocked" from Fig. 9's starts
    jobs = build_jobs("large-error", d, 2, short=True, calib_scale=0.5)
    jam = _ins("failure", "jam", force=12.0, detail="peg stuck at 0.5 mm depth")
    ctx = Context("large-error", d, jobs, [{**jam, "seed": 0}, {**jam, "seed": 1}], {})
    c = insertion_region_agrees(ctx)
    assert c["verdict"] == "CONFIRMED" and c["detail"].startswith("2/2 decided episodes as predicted")
    assert {e["predicted"] for e in c["episodes"]} == {"blocked"}
    ok = _ins("success", "engaged")
    ctx = Context("large-error", d, jobs, [{**jam, "seed": 0}, {**ok, "seed": 1}], {})
    assert insertion_region_agrees(ctx)["verdict"] == "REFUTED"


def test_insertion_region_predicts_the_system_files_fig9_campaign():
    """The system file's hand-set design (B 500, dead-zones 2 N / 0.2 N·m) from Fig. 9's starts at box ×0.5: in
    DART (docs/contact.md, 2026-12-24, the transmitted-wrench sensor) all five pegs are held on the top face
    (jams at −0.4 to 1.0 mm, 10–14 N): the face's friction μN ≈ 3.7 N is above the 2 N dead-zone (eq. 28).
    The claim predicts each episode from its own drawn calibration; the DART outcomes are the campaign's,
    written as results."""
    from sims.claims import insertion_region_agrees
    from sims.design import load_sim_design
    from sims.scenarios import build_jobs

    d = load_sim_design(None)
    jobs = build_jobs("large-error", d, 5, calib_scale=0.5)
    depth = {0: -0.2, 1: -0.1, 2: 1.0, 3: -0.4, 4: -0.1}
    res = [{**_ins("failure", "jam", force=12.0, detail=f"peg stuck at {depth[s]:.1f} mm depth"), "seed": s}
           for s in range(5)]
    c = insertion_region_agrees(Context("large-error", d, jobs, res, {}))
    assert [e["predicted"] for e in c["episodes"]] == ["blocked"] * 5
    assert c["verdict"] == "CONFIRMED"


def test_the_taught_goal_is_the_episodes_own_and_moves_the_predicted_landing():
    """The goal taught with pixel noise: :func:`sims.loop.taught_goal_tasks` is the episode's own (the same
    draws as its run), zero without pixel noise and quantisation; the analysis' approach converges to where ``Σκ_i ê_i = 0``,
    the tip then off the hole's axis by what the noisy ``s*`` implies: the predicted landing moves."""
    from dataclasses import replace

    import toolkit
    from sims.claims import predict_episode
    from sims.loop import run_episode, taught_goal_tasks

    d = load_sim_design()
    cfg = build_jobs("insertion", d, 1, short=True)[1][1]
    goal = taught_goal_tasks(d, cfg)
    r = run_episode(d, replace(cfg, t_max=0.2), keep_traces=False)
    assert set(goal) == set(r["goal_task"]) and goal
    for n, v in goal.items():
        np.testing.assert_allclose(v, r["goal_task"][n], rtol=0, atol=1e-15)
        assert np.linalg.norm(v) > 0
    quiet = taught_goal_tasks(d, replace(cfg, pixel_noise=0.0, quant_px=0.0))
    assert all(np.linalg.norm(v) < 1e-12 for v in quiet.values())
    # the approach with the taught goal: its end is where the weighted task vanishes
    w = d.design.weights[cfg.combination]
    task = toolkit.vision_task(d.design.system, w, goal_task=goal)
    e0 = task(np.zeros((1, 6)))[0]
    kc = sum(k for s, k in w.items() if s in d.design.system.cameras)
    np.testing.assert_allclose(e0, sum(k / kc * np.asarray(goal[s]) for s, k in w.items() if s in goal), atol=1e-12)
    rep = toolkit.insertion_study(d.design, grid=(1, 1, 1), worst_case=False)
    pair = rep["pairs"][cfg.combination]
    free, taught = predict_episode(d, rep, pair, cfg, {}), predict_episode(d, rep, pair, cfg)
    assert taught["landing_offset_m"] != pytest.approx(free["landing_offset_m"], abs=1e-5)


def _teaching(d, images):
    """The design ``d`` with every camera's goal taught from the mean of ``images`` images (teach_images)."""
    from dataclasses import replace

    cams = {n: replace(c, teach_images=images) for n, c in d.design.system.cameras.items()}
    return replace(d, design=d.design.replace(system=replace(d.design.system, cameras=cams)))


@pytest.mark.parametrize("images", [1, 16])     # 16: the default system's
def test_taught_goal_spread_is_the_simulations_teaching(images):
    """toolkit.study.contact.taught_goal_spread (first order, Monte Carlo over the noise) against the
    simulation's own teaching by showing at the nominal calibration: for 300 seeds, the goal the analysis'
    nonlinear task reaches with
    the episode's taught ``s*`` (Newton on ``ê_v(x) = 0``), its tip's offset from the hole's axis; medians and
    90 % points agree to the sampling error (about 10 % at 300 draws)."""
    from dataclasses import replace

    import toolkit
    from sims.loop import taught_goal_tasks
    from toolkit.analysis import contact_phase as cp
    from toolkit.study.contact import taught_goal_spread

    d = _teaching(load_sim_design(), images)
    system, w = d.design.system, d.design.weights["insertion"]
    wp = system.force_sensors["wrist"].contact.work_piece
    ref = taught_goal_spread(system, w, wp)
    one = taught_goal_spread(_teaching(d, 1).design.system, w, wp)
    assert ref["tip_median_m"] == pytest.approx(one["tip_median_m"] / np.sqrt(images), rel=1e-4)   # σ / √n (first order)
    # the images to average for ≤ a third of the lead-in at 90 %: 16 from one image (4.0 mm → 1.0 mm)
    assert one["teach_images_needed"] == 16 and one["tip_p90_m"] / 4 <= one["target_m"]
    cfg = build_jobs("insertion", d, 1, short=True, calib_scale=0.0)[1][1]     # the nominal calibration
    Mv = np.eye(6)
    lat = []
    for s in range(300):
        task = toolkit.vision_task(system, w, goal_task=taught_goal_tasks(d, replace(cfg, seed=s, quant_px=0.0)))
        x = np.zeros((1, 6))
        for _ in range(4):
            x = x - np.linalg.solve(Mv, task(x)[0])[None]
        q = cp.tip_offset_error(x, wp) - cp.tip_offset_error(np.zeros((1, 6)), wp)
        lat.append(np.hypot(q[0, 0], q[0, 1]))
    assert np.linalg.norm(task(x)) < 1e-9                      # Newton reached the taught goal
    assert np.median(lat) == pytest.approx(ref["tip_median_m"], rel=0.12)
    assert np.percentile(lat, 90) == pytest.approx(ref["tip_p90_m"], rel=0.12)


def test_the_loop_settles_at_the_taught_goal_the_analysis_computes():
    """The sign and size of the taught goal: one camera, started at the desired pose, λ = 1, never stopping
    (ε = 0 px): DART's flange settles where the analysis' task with the episode's taught goal vanishes
    (toolkit.analysis.contact_phase.loop_goal), 6.5 mm away for seed 3 taught from one image, to 5 % (the
    images' own noise at λ = 1); the noise-free goal is the desired pose itself."""
    import toolkit
    from sims.loop import run_episode, taught_goal_tasks
    from toolkit.analysis import contact_phase as cp

    d = _teaching(load_sim_design(), 1)
    cfg = EpisodeConfig(combination="right=1", eTe0=np.eye(4), seed=3, t_max=20.0, gain=1.0, epsilon_px=0.0,
                        task="position")
    r = run_episode(d, cfg, keep_traces=False)
    xg = cp.loop_goal(toolkit.vision_task(d.design.system, {"right": 1.0}, goal_task=taught_goal_tasks(d, cfg)))
    sim, ana = np.asarray(r["final_error_xyz_mm"]), xg[:3] * 1e3
    assert np.linalg.norm(ana) > 5.0
    assert np.linalg.norm(sim - ana) < 0.05 * np.linalg.norm(ana)
    assert r["final_rotation_deg"] == pytest.approx(np.degrees(np.linalg.norm(xg[3:])), rel=0.1)
    assert np.linalg.norm(cp.loop_goal(toolkit.vision_task(d.design.system, {"right": 1.0}))) < 1e-9


def test_teach_images_change_the_taught_goal_only():
    """The teaching images after the first come from their own stream (sims.loop.TEACH_STREAM): with 16
    images the goal moves towards the noise-free one, and the episode's later draws are those of the
    one-image episode (the same seed draws the same pixel noise after teaching)."""
    from sims.loop import _set_up, taught_goal_tasks

    d1, d16 = _teaching(load_sim_design(), 1), _teaching(load_sim_design(), 16)
    cfg = EpisodeConfig(combination="right=1", eTe0=np.eye(4), seed=3, t_max=1.0, task="position")
    g1, g16 = taught_goal_tasks(d1, cfg)["right"], taught_goal_tasks(d16, cfg)["right"]
    assert np.linalg.norm(g16) < 0.6 * np.linalg.norm(g1)
    e1, e16 = _set_up(d1, cfg), _set_up(d16, cfg)
    np.testing.assert_array_equal(e1.rng.normal(size=8), e16.rng.normal(size=8))
