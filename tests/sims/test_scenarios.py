"""Short versions of the four simulation scenarios.

Reference values: the paper's qualitative claims (§5.1, §5.2) and independent
derivations (sampled-data limit λ < 2/T for M = I, eq. 9).
"""

import subprocess
import sys

import numpy as np
import pytest

from sims.campaign import run_campaign
from sims.design import load_sim_design
from sims.loop import EpisodeConfig, run_episode
from sims.scenarios import analysis_verdict, build_jobs, design_envelope, sampled_data_stable, summarize
from toolkit.errors import ConfigError, InputError
from toolkit.models.geometry import pose


@pytest.fixture(scope="module")
def design():
    return load_sim_design()


def test_sampled_data_limit_matches_two_over_T():
    """e_{k+1} = (1 − λT) e_k is stable iff λ < 2/T (M = I, T = 80 ms → 25 s⁻¹)."""
    T = 0.08
    assert sampled_data_stable(np.eye(6), 24.9, T)
    assert not sampled_data_stable(np.eye(6), 25.1, T)
    # one period of delay: z² − z + λT = 0 is stable iff λT < 1
    assert sampled_data_stable(np.eye(6), 12.4, T, 1)
    assert not sampled_data_stable(np.eye(6), 12.6, T, 1)


def test_scenario1_short_one_camera_converges_within_1px(design):
    jobs = build_jobs("cover", design, 1, short=True, calib_scale=0.0)
    label, cfg, _ = jobs[0]
    assert label == "D1/one"
    r = run_episode(design, cfg, keep_traces=True)
    assert r["status"] == "success"
    assert max(r["final_pixel_error"].values()) <= 1.0
    # independent check: the true final pose error δr, mapped through the true
    # camera Jacobian (eq. 16, L W in px), is at most the 1 px stop + 3σ noise
    cam = design.system.cameras["right"]
    m = cam.matrices()
    LW = np.asarray(m["L_true"]) @ np.asarray(m["W"]) * cam.intrinsics.fx
    dr = r["traces"]["pose"][-1]
    assert np.abs(LW @ dr).max() <= 1.0 + 3 * cam.pixel_noise + 0.2
    assert r["joint_limits_respected"]


def test_scenario2_short_force_feedback_reduces_forces(design):
    """§5.2.2: combined vision + force gives much smaller contact forces than
    pure vision on the same world (same calibration error and seed)."""
    jobs = build_jobs("insertion", design, 1, short=True)
    labels = [j[0] for j in jobs]
    assert labels == ["vision", "combined"]
    res = run_campaign(None, jobs, 1, design=design)
    vis, comb = res
    assert vis["peak_force_10ms_N"] > 3.0 * comb["peak_force_10ms_N"]
    assert comb["peak_force_10ms_N"] < 100.0
    s = summarize("insertion", design, jobs, res)
    assert s["force_ratio_vision_over_combined"]["peak_force_10ms_N"] > 3.0
    assert s["clearance_mm"] <= 0.1


def test_scenario3_short_large_error_is_an_outcome(design):
    """A large 6-DOF initial error (Fig. 9) ends in a reported outcome, never a crash."""
    jobs = build_jobs("large-error", design, 1, short=True)
    _, cfg, _ = jobs[0]
    cfg = EpisodeConfig(**{**cfg.__dict__, "t_max": 5.0})
    r = run_episode(design, cfg, keep_traces=True)
    assert r["status"] in ("success", "failure")
    assert r["initial_translation_mm"] > 50.0 and r["initial_rotation_deg"] > 5.0
    assert r["traces"]["tip"].shape[1] == 3


def test_scenario4_gain_above_sampled_limit_fails_and_design_converges(design):
    """λ = 40 s⁻¹ > 2/T = 25 s⁻¹ must fail; λ = 5 s⁻¹ must converge."""
    start = pose([0.005, -0.003, -0.005], np.deg2rad([1.0, -1.0, 1.0]))
    good = EpisodeConfig(combination="cover", eTe0=start, gain=5.0, t_max=15.0)
    bad = EpisodeConfig(combination="cover", eTe0=start, gain=40.0, t_max=15.0)
    rg, rb = run_episode(design, good, False), run_episode(design, bad, False)
    assert rg["status"] == "success"
    assert rb["status"] == "failure" and rb["reason"] in ("diverged", "lost_target", "timeout")
    assert analysis_verdict(design, good)["stable_eig"]
    assert not analysis_verdict(design, bad)["stable_eig"]


def test_scenario4_handeye_yaw_100deg_is_refuted(design):
    """A hand-eye rotation of 100° about the optical axis makes M indefinite
    (analysis: unstable) and the simulated servo fails."""
    start = pose([0.005, -0.003, -0.005], np.deg2rad([1.0, -1.0, 1.0]))
    err = {"left": {"handeye_yaw_deg": 100.0}, "right": {"handeye_yaw_deg": 100.0}}
    cfg = EpisodeConfig(combination="cover", eTe0=start, gain=1.0, errors=err, t_max=20.0)
    a = analysis_verdict(design, cfg)
    assert a["min_real_eig"] < 0
    r = run_episode(design, cfg, False)
    assert r["status"] == "failure"
    assert r["t_fail"] is not None


def test_sensor_failure_renormalises_and_still_converges(design):
    """§2: the left camera fails at 2 s; κ_right becomes 1 and the task converges."""
    cfg = EpisodeConfig(combination="cover", eTe0=pose([0.005, 0.0, -0.005], [0, 0, 0]), gain=1.0,
                        t_max=20.0, fail_at={"left": 2.0})
    r = run_episode(design, cfg, False)
    assert any(e["what"] == "sensor_failed:left" for e in r["events"])
    assert r["status"] == "success"


def test_cli_bad_input_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('schema = "taskfn.system/1"\nname = 3\n')
    p = subprocess.run([sys.executable, "-m", "toolkit", "simulate", str(bad), "--scenario", "cover"],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    p = subprocess.run([sys.executable, "-m", "toolkit", "simulate", "--scenario", "nope"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "nope" in p.stderr and "Traceback" not in p.stderr


def test_camera_selection_when_a_target_starts_outside_the_image(design):
    """§5.1 algorithm 2: the right target is outside the image at the start
    (15° yaw); the left camera servoes alone until the right target enters,
    then both are used and the task converges."""
    from sims.scenarios import visible_at_start

    eTe0 = pose([0.0, 0.03, 0.0], np.deg2rad([0.0, 0.0, 15.0]))
    assert visible_at_start(design, EpisodeConfig(combination="left=1", eTe0=eTe0))
    assert not visible_at_start(design, EpisodeConfig(combination="right=1", eTe0=eTe0))
    r = run_episode(design, EpisodeConfig(combination="cover", eTe0=eTe0, gain=1.0, t_max=30.0), False)
    what = [e["what"] for e in r["events"]]
    assert what[0] == "target_lost:right" and "target_seen:right" in what
    assert r["status"] == "success"


def test_envelope_draws_are_the_analysis_region_box(design):
    """``--envelope``: every start in the box of the analysis' region (lateral ≤ L off the hole's axis, H/2 to H
    above the goal, tilted ≤ T), tilted about the lateral axis that moves the tip away from the axis (the
    region's worst sign): at perfect calibration the hole's frame is the desired flange frame."""
    env = {"lateral_mm": 6.0, "height_mm": 80.0, "tilt_deg": 2.0}
    jobs = build_jobs("large-error", design, 6, calib_scale=0.0, envelope=env)
    assert len(jobs) == 6
    for _, cfg, _ in jobs:
        T = np.asarray(cfg.eTe0, float)
        lat = T[:2, 3]
        assert np.linalg.norm(lat) <= 6e-3 + 1e-12 and 40e-3 - 1e-12 <= -T[2, 3] <= 80e-3 + 1e-12
        angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1.0, 1.0)))
        assert angle <= 2.0 + 1e-9
        # tilted to move the tip away from the hole's axis: the peg's axis leans along the lateral offset
        lean = T[:2, :3] @ np.array([0.0, 0.0, 1.0])
        assert lean @ lat >= -1e-15
    # Fig. 9's draws are not the envelope's
    assert not np.allclose(np.asarray(build_jobs("large-error", design, 1, calib_scale=0.0)[0][1].eTe0),
                           np.asarray(jobs[0][1].eTe0))


def test_envelope_starts_in_a_drawn_world_are_the_regions_map_in_the_true_hole(design):
    """With calibration errors (the peg's axis tilted in the sensor frame): every start, seen in the true hole's
    frame (sims.scenarios.hole_rotation), is within the envelope's box and tilted away from the axis; and the
    sim's start is the analysis' map, toolkit.insertion_start with the drawn peg axis (eTf = I here)."""
    import toolkit
    from sims.scenarios import envelope_start, hole_rotation
    from sims.world import PegHoleSpec
    from toolkit.models import angvec2r

    env = {"lateral_mm": 6.0, "height_mm": 80.0, "tilt_deg": 2.0}
    for _, cfg, _ in build_jobs("large-error", design, 4, calib_scale=1.0, envelope=env):
        C = hole_rotation(design, cfg.errors)
        assert np.degrees(np.arccos(np.clip(C[2, 2], -1, 1))) > 1.0         # a tilted world
        T = np.asarray(cfg.eTe0, float)
        t_h, R_h = C.T @ T[:3, 3], C.T @ T[:3, :3] @ C
        assert np.linalg.norm(t_h[:2]) <= 6e-3 + 1e-12 and 40e-3 - 1e-12 <= -t_h[2] <= 80e-3 + 1e-12
        assert np.degrees(np.arccos(np.clip((np.trace(R_h) - 1) / 2, -1.0, 1.0))) <= 2.0 + 1e-9
        assert (R_h @ np.array([0.0, 0.0, 1.0]))[:2] @ t_h[:2] >= -1e-15
    e = cfg.errors["wrist"]
    fRp = PegHoleSpec(axis_tilt_deg=(e["normal_tilt_x_deg"], e["normal_tilt_y_deg"])).fRp()
    x = toolkit.insertion_start(5.0, 60.0, 1.5, 0.7, fRp)
    T = envelope_start(design, cfg.errors, 5.0, 60.0, 1.5, 0.7)
    np.testing.assert_allclose(T[:3, 3], x[:3], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.asarray(angvec2r(x[3:]), float), atol=1e-12)


def test_envelope_is_refused_where_it_has_no_meaning(design):
    env = {"lateral_mm": 4.0, "height_mm": 80.0, "tilt_deg": 1.0}
    with pytest.raises(InputError, match="large-error only"):
        build_jobs("insertion", design, 1, envelope=env)
    with pytest.raises(InputError, match="lateral offset or tilt > 0"):
        build_jobs("large-error", design, 1, envelope={**env, "lateral_mm": 0.0, "tilt_deg": 0.0})
    with pytest.raises(ConfigError, match=r"verdicts\.envelope_insertion.*missing"):
        design_envelope(design)          # the system file's own values: no verdicts


def test_jam_window_and_horizon_are_the_vision_loops_time_constants(design, tmp_path):
    """The jam watch's window is one time constant 1/(λ κ_c) of the vision loop (at least 10 s, at most half
    the episode), the horizon eight (insertion) or fifteen (large error): the paper's λ = 0.1 with κ_c = 0.5
    watches 20 s, its vision-only variant (κ_c = 1) 10 s; a design at λ = 0.025 with κ_c = 0.8 watches 50 s
    (vision alone 40 s), 10 s in a --short insertion (20 s episodes); a weight set without a camera, 10 s."""
    from sims.scenarios import jam_window, vision_time_constant
    from toolkit.spec.system_file import default_system_path

    assert vision_time_constant(design, "insertion") == pytest.approx(1 / (0.1 * 0.5))
    assert jam_window(design, "insertion") == pytest.approx(20.0)
    assert jam_window(design, "right=1") == pytest.approx(10.0)
    assert vision_time_constant(design, "wrist=1") == np.inf and jam_window(design, "wrist=1") == 10.0
    text = default_system_path().read_text()
    for old, new in (("gain = 0.1 ", "gain = 0.025 "), ("right = 0.5\nwrist = 0.5", "right = 0.8\nwrist = 0.2")):
        assert old in text
        text = text.replace(old, new)
    slow = tmp_path / "slow.toml"
    slow.write_text(text)
    d = load_sim_design(slow)
    assert jam_window(d, "insertion") == pytest.approx(1 / (0.025 * 0.8))
    for name, tc in (("insertion", 8.0), ("large-error", 15.0)):
        for label, cfg, _ in build_jobs(name, d, 1):
            assert cfg.t_max == pytest.approx(tc * 50.0)
            assert cfg.jam_window_s == pytest.approx(40.0 if label == "vision" else 50.0)
    assert all(cfg.jam_window_s == 10.0 for _, cfg, _ in build_jobs("insertion", d, 1, short=True))
    fast = tmp_path / "fast.toml"
    fast.write_text(default_system_path().read_text().replace("gain = 0.1 ", "gain = 1.0 "))
    assert jam_window(load_sim_design(fast), "insertion") == 10.0     # τ = 2 s: the 10 s floor
