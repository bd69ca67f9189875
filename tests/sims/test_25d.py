"""The simulation runs 2.5-D cameras (eq. 18): the homography pipeline from simulated pixels in the loop."""

from __future__ import annotations

import pytest

from sims.design import load_sim_design
from sims.loop import run_episode
from sims.scenarios import build_jobs
from toolkit.spec.system_file import example_25d_system_path


@pytest.fixture(scope="module")
def design():
    return load_sim_design(example_25d_system_path())


@pytest.mark.parametrize("variant", ["D2/one", "D1/two"])
def test_25d_cover_episode_converges_under_calibration_error(design, variant):
    # D2 is mainly a rotation (6° about x, 5 mm): the near-pure-rotation homography with pixel noise, where the
    # decomposed normals are noise, must not stop the controller (Camera25DLaw selects non-strictly)
    _label, cfg, _ = next(j for j in build_jobs("cover", design, seeds=1) if j[0] == variant)
    assert cfg.errors  # drawn in the box ×1
    r = run_episode(design, cfg, keep_traces=False)
    assert r["reason"] == "converged", r.get("detail")
    assert r["final_translation_mm"] < 10.0 and r["final_rotation_deg"] < 1.0


def test_refute_analysis_of_25d_cameras_is_eq18_M(design):
    """The refute scenario's errors leave the intrinsics exact, so each 2.5-D camera has its Jacobian at the goal,
    M = Ŵ⁻¹ L̂⁻¹ L W (eq. 18): a hand-eye yaw of 100° makes Σ κ M lose positivity, 0° keeps M = I."""
    import numpy as np

    from sims.scenarios import analysis_verdict
    from toolkit.paper import min_real_eig

    jobs = {label: cfg for label, cfg, _ in build_jobs("refute", design, seeds=1, short=True)}
    a0, a100 = analysis_verdict(design, jobs["yaw=0"]), analysis_verdict(design, jobs["yaw=100"])
    assert a0["stable_eig"] and a0["min_real_eig"] == pytest.approx(1.0, abs=1e-9)
    assert not a100["stable_eig"]
    # independent reference: central differences of the numeric pipeline (pixels → DLT → decomposition → law)
    # at the goal along flange twists (with exact intrinsics the task is differentiable there)
    from toolkit.models.geometry import angvec2r, homogeneous

    err = jobs["yaw=100"].errors
    step = 1e-6

    def fd(cam, e):
        def task(eta):
            X = np.asarray(homogeneous(angvec2r(eta[3:]), eta[:3]), float)
            return cam.task_function_25d(e, cam.desired_in_current(e, X))
        return np.column_stack([(task(step * d) - task(-step * d)) / (2 * step) for d in np.eye(6)])

    M = sum(0.5 * fd(design.system.cameras[n], err[n]) for n in ("left", "right"))
    assert a100["min_real_eig"] == pytest.approx(float(min_real_eig(M)), abs=1e-4)


def test_cli_simulate_refute_short_on_the_25d_example_is_confirmed(tmp_path, capsys):
    from toolkit import cli

    assert cli.main(["simulate", str(example_25d_system_path()), "--scenario", "refute", "--short",
                     "-o", str(tmp_path / "ref")]) == 0
    assert "verdict: CONFIRMED" in capsys.readouterr().out


def test_undefined_25d_features_end_the_episode_as_a_named_outcome(design, monkeypatch):
    # a degenerate measurement in the loop is an outcome (undecided for the claims), never an exception
    from sims.claims import UNDECIDED, episode_outcome
    from toolkit.errors import NumericsError
    from toolkit.paper import Camera25DLaw

    def broken(self, s, z_hat=None):
        raise NumericsError("homography_dlt: degenerate points")

    monkeypatch.setattr(Camera25DLaw, "task", broken)
    _label, cfg, _ = next(j for j in build_jobs("cover", design, seeds=1, short=True) if j[0] == "D1/two")
    r = run_episode(design, cfg, keep_traces=False)
    assert r["reason"] == "features_undefined" and "degenerate" in r["detail"]
    assert episode_outcome(r, cfg, "convergence")[0] == UNDECIDED
