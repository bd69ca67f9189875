"""Core checks of the DART PA-10 simulation (sims/)."""

import numpy as np
import pytest

from sims.design import load_sim_design
from sims.loop import EpisodeConfig, desired_flange_pose, run_episode
from sims.pa10 import PA10Spec
from sims.world import Q_NOMINAL, build_plant, ik
from toolkit.models.geometry import pose


@pytest.fixture(scope="module")
def design():
    return load_sim_design()


def test_variant_a_flange_height_at_zero():
    """q = 0: the arm stands straight up; flange at 0.317+0.450+0.480+0.070 m (variant A)."""
    plant = build_plant(np.eye(4))
    plant.arm.setPositions(np.zeros(plant.arm.getNumDofs()))
    assert np.allclose(plant.wTe()[:3, 3], [0, 0, 1.317], atol=1e-12)
    s = PA10Spec()
    assert s.torque_limits.tolist() == [200, 200, 80, 80, 15, 15, 10]


def test_resolved_rate_tracks_body_twist():
    """q̇ = J⁺ v_r with SERVO joints reproduces a constant flange twist [v; ω]."""
    plant = build_plant(np.eye(4))
    full = np.zeros(plant.arm.getNumDofs())
    full[:7] = Q_NOMINAL
    plant.arm.setPositions(full)
    v = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    T0 = plant.wTe()
    cmd = np.zeros_like(full)
    for _ in range(1000):
        J = plant.jacobian_paper()
        cmd[:7] = J.T @ np.linalg.solve(J @ J.T, v)
        plant.arm.setCommands(cmd)
        plant.world.step()
    d = np.linalg.inv(T0) @ plant.wTe()
    assert np.allclose(d[:3, 3], [0.01, 0, 0], atol=2e-5)


def test_ik_reaches_offset_pose():
    wTe = desired_flange_pose()
    plant = build_plant(np.eye(4))
    goal = wTe @ pose([0.02, -0.01, 0.03], [0.05, -0.03, 0.1])
    q = ik(plant.arm, plant.flange, goal, Q_NOMINAL)
    assert np.allclose(plant.wTe(), goal, atol=1e-8)
    assert np.all(np.abs(q) <= PA10Spec().q_upper)


def _press_on_top_face(drag: float = 0.0, hold_ticks: int = 0):
    """The peg pushed onto a wall's top face (2 cm sideways of the opening) at 5 mm/s, dragged sideways at
    ``drag`` m/s, then held still for ``hold_ticks`` ticks."""
    wTe = desired_flange_pose()
    plant = build_plant(np.eye(4), wTe, with_hole=True, detector="ode")
    q0 = ik(plant.arm, plant.flange, wTe @ pose([0.0, 0.0, -0.026], [0, 0, 0]), Q_NOMINAL)
    q0 = ik(plant.arm, plant.flange, wTe @ pose([0.020, 0.0, -0.026], [0, 0, 0]), q0)
    full = np.zeros(plant.arm.getNumDofs())
    full[:7] = q0
    plant.arm.setPositions(full)
    cmd = np.zeros_like(full)
    for k in range(600 + hold_ticks):
        v = np.array([drag, 0.0, 0.005, 0, 0, 0]) if k < 600 else np.zeros(6)
        J = plant.jacobian_paper()
        cmd[:7] = J.T @ np.linalg.solve(J @ J.T, v)
        plant.arm.setCommands(cmd)
        plant.world.step()
    return plant


def test_mount_sign_pressing_gives_positive_fz():
    """Pushing the peg onto the hole's rim: the wrench the tool exerts on the
    environment has f_z > 0 along the insertion axis (sensor z)."""
    plant = _press_on_top_face()
    assert plant.transmitted_wrench()[2] > 20.0


def test_sensor_reads_the_wrench_that_balances_the_contacts():
    """At rest on the top face after a sideways drag, the sensor's wrench is the one the contacts exert
    (DART's constraint forces on the mount's coordinates, ``[t; f]``), obeys Coulomb's cone (μ = 0.3), and
    the mount's deflection ``−K δ`` is not it: DART integrates the springs implicitly, so with the light
    tool the deflection overstates the normal force (why the sensor does not read it)."""
    plant = _press_on_top_face(drag=0.004, hold_ticks=500)
    w = plant.transmitted_wrench()
    cf = np.asarray(plant.arm.getConstraintForces())[7:13]          # on the tool, DART order [t; f]
    assert np.allclose(w, -np.concatenate([cf[3:], cf[:3]]), rtol=5e-3, atol=1e-3)
    assert np.linalg.norm(plant.mount_velocity()) < 1e-4                # at rest (m/s, rad/s)
    assert np.hypot(w[0], w[1]) <= 0.3 * w[2] * (1 + 1e-6)
    k_lin = plant.mount.getSpringStiffness(3)
    assert -k_lin * plant.mount_deflection()[2] > 1.5 * w[2]


def test_noise_free_cover_converges_like_one_camera(design):
    """Without noise and calibration error, M = I (eq. 9) for both cameras and
    a pure translation gives identical trajectories with 1 or 2 cameras."""
    out = {}
    for comb in ("right=1", "cover"):
        cfg = EpisodeConfig(combination=comb, eTe0=pose([0.01, 0.005, -0.01], [0, 0, 0]), t_max=40,
                            pixel_noise=0.0, quant_px=0.0)
        out[comb] = run_episode(design, cfg, keep_traces=False)
    for r in out.values():
        assert r["status"] == "success"
    assert abs(out["cover"]["final_translation_mm"] - out["right=1"]["final_translation_mm"]) < 0.05


def test_eq10_exponential_decrease_at_gain_lambda(design):
    """Noise-free, perfectly calibrated, small translation: M = I (eq. 9), so
    ė = −λ e (eq. 10) sampled every T = 80 ms gives e(t) ≈ e(0)(1 − λT)^{t/T}.
    With λ = 1 s⁻¹ after 3 s: 0.92^37.5 = 0.044 (exp(−3) = 0.050); the robot
    lag (20 ms) and the hold shift this by a few per cent."""
    cfg = EpisodeConfig(combination="cover", eTe0=pose([0.001, 0.001, -0.001], [0, 0, 0]), gain=1.0,
                        t_max=3.0, pixel_noise=0.0, quant_px=0.0, epsilon_px=-1.0)
    r = run_episode(design, cfg, keep_traces=True)
    P = r["traces"]["pose"]
    ratio = np.linalg.norm(P[-1, :3]) / np.linalg.norm(P[0, :3])
    assert 0.035 < ratio < 0.065
    assert np.abs(P[-1, 3:]).max() < 1e-4  # a pure translation stays a translation


def test_regression_pin_noise_free_episode(design):
    """Regression pin (bit-for-bit deterministic physics): the flange pose after
    2 s of a noise-free two-camera servo from a 6-DOF offset."""
    import json
    from pathlib import Path

    pin = json.loads((Path(__file__).parent / "fixtures" / "sims_pin.json").read_text())
    cfg = EpisodeConfig(combination="cover", eTe0=pose(pin["xyz_m"], pin["rpy_rad"]), gain=pin["gain"],
                        t_max=pin["t_s"], pixel_noise=0.0, quant_px=0.0, epsilon_px=-1.0)
    r = run_episode(design, cfg, keep_traces=True)
    assert np.allclose(r["traces"]["pose"][-1], pin["final_pose"], atol=1e-7)


def test_controller_adaptive_gain_and_renormalisation():
    """v_r = −λ(‖ê‖∞) Σ κ_i ê_i with the design's adaptive law; a failed sensor's
    κ goes to 0 and the others are renormalised (§2)."""
    from sims.controller import Controller
    from toolkit.paper.law import ForceLaw, adaptive_gain

    law = ForceLaw.from_design(np.full(6, 100.0), np.zeros(6), np.eye(4))
    a = {"lambda_0": 4.0, "lambda_inf": 1.0, "slope_0": 50.0}
    ctrl = Controller({}, {"f1": law, "f2": law}, {"f1": 0.25, "f2": 0.75}, gain=9.0, adaptive=a)
    ctrl.fail("f2")  # before any sample: only f1 remains, κ_f1 = 1
    tau = np.array([10.0, 0, 0, 0, 0, 0])
    ctrl.on_wrench("f1", tau)
    e = law.task(tau)
    lam = adaptive_gain(float(np.abs(e).max()), 4.0, 1.0, 50.0)
    assert ctrl.state.active == {"f1": 1.0}
    assert np.allclose(ctrl.v_r, -lam * e)
    assert 1.0 < lam < 4.0
