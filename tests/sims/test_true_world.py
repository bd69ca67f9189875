"""The simulated world follows the design's error model (one truth for the analysis and the simulation)."""

import numpy as np
import pytest

from sims.design import load_sim_design
from sims.loop import EpisodeConfig, _hole_frame, desired_flange_pose, true_world
from sims.scenarios import insertion_t_max, sample_errors
from sims.world import build_plant


@pytest.fixture(scope="module")
def design():
    return load_sim_design()


def test_sample_errors_scale_the_box_about_zero(design):
    # ErrorBox.scaled: depth_scale [−0.30, 0.50] × 0.5 → [−0.15, 0.25] (the example), never [−0.1, 0.3]
    draws = np.array([sample_errors(design, s, 0.5)["left"]["depth_scale"] for s in range(400)])
    assert draws.min() >= -0.15 and draws.max() <= 0.25
    assert draws.min() < -0.13 and draws.max() > 0.23
    assert sample_errors(design, 3, 0.0) == {}
    # scale 1: the whole box, lo + (hi − lo)·u with the seed's u (the draw of the former midpoint formula)
    box = design.system.box
    u = np.random.default_rng(10_000 + 7).random(box.dim)
    i = next(j for j, p in enumerate(box.params) if p.sensor == "right" and p.name == "depth_scale")
    assert sample_errors(design, 7, 1.0)["right"]["depth_scale"] == pytest.approx(box.lo[i] + (box.hi[i] - box.lo[i]) * u[i])


def test_mount_stiffness_and_contact_normal_follow_the_drawn_error(design):
    err = {"wrist": {"stiffness_scale": 0.5, "normal_tilt_x_deg": 4.0, "normal_tilt_y_deg": -3.0}}
    cfg = true_world(design, EpisodeConfig(combination="insertion", errors=err, task="insertion"))
    f = design.system.force_sensors["wrist"]
    assert cfg.mount.k_lin == pytest.approx(1.5 * f.contact.points[0].stiffness)
    assert cfg.peg.axis_tilt_deg == (4.0, -3.0)
    # the peg's axis in the sensor frame is the analysis' true normal Rx·Ry·n̂ (ForceSubsystem.stiffness)
    K = np.asarray(f.stiffness(err["wrist"]), float)[:3, :3]
    n_true = np.linalg.eigh(K)[1][:, -1]
    axis = cfg.peg.fRp() @ np.array([0.0, 0.0, 1.0])
    assert abs(axis @ n_true) == pytest.approx(1.0, abs=1e-12)
    # the work piece is the system's (one description for analysis and simulation)
    wp = f.contact.work_piece
    assert cfg.peg.tip_z == pytest.approx(wp.tip_offset) and cfg.peg.chamfer == wp.chamfer
    assert cfg.peg.clearance == wp.clearance and cfg.peg.insertion_depth == wp.insertion_depth


def test_the_tilted_hole_is_aligned_with_the_tilted_peg_at_the_taught_pose(design):
    err = {"wrist": {"normal_tilt_x_deg": 6.0, "normal_tilt_y_deg": 5.0}}
    cfg = true_world(design, EpisodeConfig(combination="insertion", errors=err, task="insertion"))
    wTe = desired_flange_pose()
    eTf = design.true_eTf("wrist", err)
    plant = build_plant(eTf, wTe, with_hole=True, peg=cfg.peg, mount=cfg.mount, detector="ode")
    hole = _hole_frame(cfg, wTe, eTf)
    tip = hole.tip(wTe @ eTf)
    assert np.allclose(tip, [0.0, 0.0, cfg.peg.insertion_depth], atol=1e-12)
    wTh = np.linalg.inv(hole.hTw)
    axis_w = (wTe @ eTf)[:3, :3] @ cfg.peg.fRp() @ np.array([0.0, 0.0, 1.0])
    assert wTh[:3, 2] @ axis_w == pytest.approx(1.0, abs=1e-12)
    assert plant.hole is not None


def test_insertion_timeout_gives_a_slow_design_the_time_its_rate_needs(design):
    assert insertion_t_max(design, "insertion", 300.0) == 300.0          # λ = 0.1, κ_c = 0.5: 8 / 0.05 = 160 s
    slow = design.with_gain(0.02)
    assert insertion_t_max(slow, "insertion", 300.0) == pytest.approx(8.0 / (0.02 * 0.5))
    # Fig. 9's episodes: as many time constants as their 300 s give the paper's design (15 at λ κ_c = 0.05)
    from sims.scenarios import LARGE_ERROR_TIME_CONSTANTS, build_jobs
    assert insertion_t_max(design, "insertion", 300.0, LARGE_ERROR_TIME_CONSTANTS) == pytest.approx(300.0)
    jobs = build_jobs("large-error", slow, 1)
    assert jobs[0][1].t_max == pytest.approx(15.0 / (0.02 * 0.5))
    # --time-constants: a longer horizon for both insertion scenarios, the other scenarios untouched
    assert build_jobs("large-error", slow, 1, time_constants=20.0)[0][1].t_max == pytest.approx(20.0 / 0.01)
    ins = build_jobs("insertion", slow, 1, time_constants=12.0)
    assert [cfg.t_max for _, cfg, _ in ins] == pytest.approx([12.0 / 0.01] * len(ins))
    from toolkit.errors import InputError
    for bad in (0.0, -3.0, float("inf"), float("nan")):
        with pytest.raises(InputError, match="--time-constants must be a finite number > 0"):
            build_jobs("insertion", slow, 1, time_constants=bad)
    with pytest.raises(InputError, match="horizon of insertion and large-error only, not of 'cover'"):
        build_jobs("cover", slow, 1, time_constants=12.0)
    with pytest.raises(InputError, match="no effect with --short"):
        build_jobs("insertion", slow, 1, short=True, time_constants=12.0)


def test_elastic_arm_is_the_joint_compliance_in_series_with_the_mount():
    from sims.loop import elastic_mount
    from sims.world import MountSpec

    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    K = np.full(7, 1e4)
    m = elastic_mount(J, MountSpec(), K)
    C = J @ J.T / 1e4
    assert 1.0 / m.k_lin == pytest.approx(1.0 / 2e5 + np.trace(C[:3, :3]) / 3)
    assert 1.0 / m.k_rot == pytest.approx(1.0 / 2e3 + np.trace(C[3:, 3:]) / 3)
    assert m.c_lin / np.sqrt(m.k_lin) == pytest.approx(MountSpec().c_lin / np.sqrt(2e5))
    # an infinitely stiff arm leaves the mount as it is
    assert elastic_mount(J, MountSpec(), np.full(7, 1e30)).k_lin == pytest.approx(2e5)


def test_insertion_starts_on_the_tilted_hole_axis(design):
    # §5.2: the insertion is "a pure translation along the insertion axis": the start of the insertion
    # scenario is 35 mm back along the TRUE hole axis, so the tip starts on that axis (not 35·sin 12° off)
    from sims.scenarios import build_jobs

    err = {"wrist": {"normal_tilt_x_deg": 9.0, "normal_tilt_y_deg": -7.0}}
    cfg = true_world(design, EpisodeConfig(combination="insertion", errors=err, task="insertion"))
    wTe = desired_flange_pose()
    eTf = design.true_eTf("wrist", err)
    hole = _hole_frame(cfg, wTe, eTf)
    from sims.scenarios import hole_displacement

    eTe0 = hole_displacement(design, err, (0.0, 0.0, -35.0), (0.0, 0.0, 0.0))
    tip = hole.tip(wTe @ eTe0 @ eTf)
    assert np.allclose(tip, [0.0, 0.0, cfg.peg.insertion_depth - 0.035], atol=1e-12)
    # a lateral offset in the hole's frame stays perpendicular to the axis
    eTe1 = hole_displacement(design, err, (20.0, 0.0, -35.0), (0.0, 0.0, 0.0))
    assert np.allclose(hole.tip(wTe @ eTe1 @ eTf), [0.02, 0.0, cfg.peg.insertion_depth - 0.035], atol=1e-12)
    # the scenario's episodes use it with their own drawn tilt
    for _label, c, _ in build_jobs("insertion", design, seeds=2, short=True):
        e = c.errors
        assert np.allclose(c.eTe0, hole_displacement(design, e, (0, 0, -35.0), (0, 0, 0)))
