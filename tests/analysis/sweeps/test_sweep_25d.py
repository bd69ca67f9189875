"""`taskfn sweep` on a system with 2.5-D cameras (issue 15): the directional margin over grids and samples.

The quantity is the report's (``toolkit.analysis.directional.directional_margins``): at exact calibration the
2.5-D task's M is I₆ (eq. 18 with L̂ = L), so μ = 1; with exact intrinsics the task has the Jacobian
``M = Ŵ⁻¹ L̂⁻¹(d̂*, s*) L(d*, s*) W`` (eq. 18) and μ over the direction set is ``min ξᵀ M ξ`` over it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import toolkit as tf
from toolkit.analysis.directional import directional_margins, unit_directions
from toolkit.analysis.sweeps import grid_design, run_sweep, sample_design
from toolkit.errors import InputError
from toolkit.spec.system_file import example_25d_system_path

#: O(h) of the one-sided differences (h = 1e-5) and the pipeline's rounding near the goal
DIRECTIONAL_TOL = 1e-4


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def test_eq18_exact_calibration_gives_mu_one_for_every_camera_and_combination(system):
    ds = run_sweep(system, grid_design(["left.handeye_yaw_deg"], 1))
    v = ds["directional"].sel(output=["left", "right", "cover", "insertion"]).values.reshape(-1)
    np.testing.assert_allclose(v, [1.0, 1.0, 1.0, 0.5], atol=DIRECTIONAL_TOL)   # insertion: κ_c = 0.5, M_f rank 1
    assert abs(float(ds["directional"].sel(output="wrist").values.reshape(-1)[0])) < DIRECTIONAL_TOL


def test_eq18_grid_with_exact_intrinsics_is_min_of_xi_M_xi_over_the_directions(system):
    """Hand-eye yaw and depth errors: the sweep's μ is min over the 76 directions of ξᵀ M ξ, M the closed form."""
    ds = run_sweep(system, grid_design(["left.handeye_yaw_deg", "left.depth_scale"], [3, 2]))
    D = unit_directions()
    for yaw in ds["left.handeye_yaw_deg"].values:
        for dsc in ds["left.depth_scale"].values:
            err = {"handeye_yaw_deg": float(yaw), "depth_scale": float(dsc)}
            M = np.asarray(system.cameras["left"].M_25d(err), float)
            ref = float(np.min(np.einsum("ij,jk,ik->i", D, M, D)))
            got = float(ds["directional"].sel({"left.handeye_yaw_deg": yaw, "left.depth_scale": dsc},
                                              ).sel(output="left"))
            assert got == pytest.approx(ref, abs=DIRECTIONAL_TOL)


def test_samples_with_intrinsic_errors_equal_the_reports_margins(system):
    design = sample_design(6, "sobol", 3, [], {})
    ds = run_sweep(system, design)
    th = design.validate(system.box).points(system.box)
    for i in (0, 5):
        ref = directional_margins(system, th[i])
        np.testing.assert_allclose(ds["directional"].values[i], [ref[o] for o in system.output_names], rtol=0,
                                   atol=1e-12)
    s = json.loads(ds.attrs["summary"])
    assert s["outputs"]["cover"]["directional"]["fraction_holding"] == 1.0
    assert ds.attrs["backend"] == "directional"


def test_a_25d_sweep_refuses_the_2d_quantities_and_backends(system):
    with pytest.raises(InputError, match="directional"):
        run_sweep(system, grid_design(["left.fx_scale"], 2), quantities=["lambda_min_sym"])
    with pytest.raises(InputError, match=r"2\.5-D"):
        run_sweep(system, grid_design(["left.fx_scale"], 2), backend="compiled")
    with pytest.raises(InputError, match=r"2\.5-D"):
        run_sweep(tf.load_system(), grid_design(["left.fx_scale"], 2), backend="directional")


def test_a_25d_sweep_checkpoints_small_chunks_and_resumes(system, tmp_path):
    """Default chunk for 2.5-D (32 points): a stopped sweep keeps its chunks and a resume computes the rest."""
    out = tmp_path / "s.nc"
    design = grid_design(["left.fx_scale"], 40)
    assert run_sweep(system, design, out, max_chunks=1) is None
    assert len(list((tmp_path / "s.nc.parts").glob("chunk_*.npz"))) == 1
    ds = run_sweep(system, design, out, resume=True)
    run = json.loads(ds.attrs["run"])
    assert (run["chunks_reused"], run["chunks_computed"]) == (1, 1)
    assert np.all(np.isfinite(ds["directional"].values))
    ds.close()


def test_cli_sweep_of_the_25d_example_default_options_with_a_map(tmp_path, capsys):
    from toolkit import cli

    out, png = tmp_path / "s.nc", tmp_path / "map.png"
    assert cli.main(["sweep", str(example_25d_system_path()), "--params", "left.u0_px,left.fy_scale",
                     "--grid", "3,3", "-o", str(out), "--map", str(png), "--of", "left", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["backend"] == "directional" and res["map"]["quantity"] == "directional"
    assert png.stat().st_size > 10_000
    assert 0.5 < res["summary"]["outputs"]["left"]["directional"]["min"] < 1.0
    # plot reads the quantity from the results
    assert cli.main(["plot", str(out), "-o", str(tmp_path / "p.png"), "--of", "cover"]) == 0
    assert "directional" in capsys.readouterr().out


def test_cli_sweep_of_a_25d_system_with_a_2d_quantity_is_exit_2_and_writes_nothing(tmp_path, capsys):
    from toolkit import cli

    out = tmp_path / "sweep.nc"
    assert cli.main(["sweep", str(example_25d_system_path()), "--samples", "4", "--quantities", "min_real_eig",
                     "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "directional" in err
    assert list(tmp_path.iterdir()) == []
