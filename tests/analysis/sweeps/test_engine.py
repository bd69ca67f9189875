"""Sweep engine: results, summary reduced on the fly, NetCDF round trip, provenance."""

from __future__ import annotations

import json

import numpy as np
import pytest

import toolkit
from toolkit.analysis.sweeps import grid_design, open_results, run_sweep, sample_design, sample_points, summary_of
from toolkit.analysis.sweeps.engine import _flat_boxes
from toolkit.errors import InputError
from toolkit.paper import positivity as conditions
from toolkit.spec.system_file import load_system


@pytest.fixture(scope="module")
def system():
    return load_system()


def test_flat_range_boxes_cover_exactly_once():
    shape = (5, 7, 3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = sorted(rng.integers(0, 105, 2))
        hit = np.zeros(shape, int)
        total = 0
        for sl, off, n in _flat_boxes(shape, a, b):
            blk = np.arange(off, off + n).reshape(tuple(s.stop - s.start for s in sl))
            np.testing.assert_array_equal(np.arange(105).reshape(shape)[sl], blk)
            hit[sl] += 1
            total += n
        assert total == b - a
        assert np.all(hit.reshape(-1)[a:b] == 1) and hit.sum() == b - a


def test_grid_sweep_values_and_summary(system, tmp_path):
    keys = ["left.handeye_yaw_deg", "wrist.normal_tilt_x_deg"]
    d = grid_design(keys, [23, 19])
    ds = run_sweep(system, d, tmp_path / "g.nc", chunk=50, backend="numpy", margin=1e-9)
    assert ds["lambda_min_sym"].dims == (*keys, "output")
    np.testing.assert_allclose(ds[keys[0]].values, np.linspace(-5, 5, 23))
    assert ds[keys[0]].attrs["units"] == "deg"
    # values: the reference evaluation at the grid points
    th = system.box.grid(keys, [23, 19])
    Ms = system.evaluate(th)
    for n in system.output_names:
        want = conditions.lambda_min_sym(Ms[n]).reshape(23, 19)
        np.testing.assert_allclose(ds["lambda_min_sym"].sel(output=n).values, want, atol=1e-9)
    # summary: min and its location, fraction holding
    s = summary_of(ds)
    assert s["n_points"] == 23 * 19
    for n in system.output_names:
        for q in ("lambda_min_sym", "min_real_eig"):
            a = ds[q].sel(output=n).values.reshape(-1)
            e = s["outputs"][n][q]
            assert e["min"] == a.min()
            assert e["argmin_index"] == int(np.argmin(a))
            assert e["fraction_holding"] == np.mean(a > 1e-9)
            np.testing.assert_allclose([e["argmin"][k] for k in system.box.keys], th[np.argmin(a)])
    # provenance
    assert ds.attrs["system_sha256"] == system.source_sha256
    assert ds.attrs["taskfn_version"] == toolkit.__version__
    assert ds.attrs["backend"] == "numpy"
    assert json.loads(ds.attrs["design"]) == d.to_dict()
    # the point contact is only semidefinite: it must not "hold" with a margin
    assert s["outputs"]["wrist"]["lambda_min_sym"]["fraction_holding"] == 0.0
    ds.close()


def test_sample_sweep_file_equals_memory(system, tmp_path):
    d = sample_design(3000, "sobol", seed=4)
    mem = run_sweep(system, d, None, chunk=700, backend="compiled")
    f = run_sweep(system, d, tmp_path / "s.nc", chunk=700, backend="compiled")
    assert mem["lambda_min_sym"].dims == ("sample", "output")
    for q in ("lambda_min_sym", "min_real_eig"):
        np.testing.assert_array_equal(f[q].values, mem[q].values)
    # θ is not stored per point: regenerated from the recorded design and box, the points the sweep evaluated
    assert not any(k in f.variables for k in system.box.keys)
    np.testing.assert_array_equal(sample_points(f), d.points(system.box))
    np.testing.assert_array_equal(sample_points(f, 1234, 1300), d.points(system.box)[1234:1300])
    np.testing.assert_array_equal(sample_points(mem, 10, 20), d.points(system.box)[10:20])
    assert summary_of(f) == summary_of(mem)
    assert int(f.attrs["seed"]) == 4
    f.close()
    again = open_results(tmp_path / "s.nc")
    assert again.attrs["schema"] == "taskfn.sweep/1"
    again.close()
    assert not (tmp_path / "s.nc.parts").exists()  # checkpoints removed once assembled


def test_existing_output_and_mismatched_resume_are_user_errors(system, tmp_path):
    d = sample_design(500, "random", seed=1)
    run_sweep(system, d, tmp_path / "r.nc", chunk=100, backend="numpy").close()
    with pytest.raises(InputError, match="exists"):
        run_sweep(system, d, tmp_path / "r.nc", chunk=100, backend="numpy")
    run_sweep(system, d, tmp_path / "r.nc", chunk=100, backend="numpy", overwrite=True).close()
    assert run_sweep(system, d, tmp_path / "p.nc", chunk=100, backend="numpy", max_chunks=2) is None
    with pytest.raises(InputError, match="--resume"):
        run_sweep(system, d, tmp_path / "p.nc", chunk=100, backend="numpy")
    with pytest.raises(InputError, match="design"):
        run_sweep(system, sample_design(500, "random", seed=2), tmp_path / "p.nc", backend="numpy", resume=True)


@pytest.mark.parametrize("key", ["left.handeye_yaw_deg", "left.handeye_pitch_deg", "left.handeye_roll_deg"])
def test_eq15_pure_handeye_rotation_gives_cos(system, key):
    """Only a hand-eye rotation error θ: L̂* = L, so M = Ŵ⁻¹W (eq. 15), the twist
    transform of a rigid motion — similar to blockdiag(R, R), eigenvalues 1, e^{±iθ}
    (twice). So min Re eig(M_left) = cos θ, and for the cover pair 0.5 (M_left + I)
    (eq. 14) it is (1 + cos θ)/2; λ_min(sym M) ≤ min Re eig (field of values).
    """
    d = grid_design([key], [241], ranges={key: (-120.0, 120.0)})
    ds = run_sweep(system, d, None, chunk=100, backend="compiled")
    th = np.deg2rad(ds[key].values)
    mr = ds["min_real_eig"]
    lm = ds["lambda_min_sym"]
    np.testing.assert_allclose(mr.sel(output="left").values, np.cos(th), atol=1e-12)
    np.testing.assert_allclose(mr.sel(output="cover").values, 0.5 * (1 + np.cos(th)), atol=1e-12)
    np.testing.assert_allclose(mr.sel(output="right").values, 1.0, atol=1e-12)
    np.testing.assert_allclose(lm.sel(output="right").values, 1.0, atol=1e-12)
    assert np.all(lm.values <= mr.values + 1e-12)
    s = summary_of(ds)["outputs"]["left"]["min_real_eig"]
    assert s["fraction_holding"] == np.mean(np.cos(th) > 1e-9)


def test_resume_of_a_finished_sweep_computes_nothing(system, tmp_path):
    d = sample_design(600, "sobol", seed=1)
    out = tmp_path / "f.nc"
    run_sweep(system, d, out, chunk=200, backend="numpy").close()
    mtime = out.stat().st_mtime_ns
    ds = run_sweep(system, d, out, backend="numpy", resume=True)
    assert out.stat().st_mtime_ns == mtime and json.loads(ds.attrs["run"])["chunks_computed"] == 3
    ds.close()
    with pytest.raises(InputError, match="different sweep"):
        run_sweep(system, sample_design(600, "sobol", seed=2), out, backend="numpy", resume=True)


def test_store_theta_writes_the_coordinates_and_sample_points_reads_them(system, tmp_path):
    """--store-theta: the θ coordinates of every point, equal to the regenerated ones; the file without them is
    smaller by their 8 bytes × 25 parameters per point (less compression)."""
    d = sample_design(4096, "sobol", seed=3)
    a = run_sweep(system, d, tmp_path / "a.nc", backend="compiled")
    b = run_sweep(system, d, tmp_path / "b.nc", backend="compiled", store_theta=True)
    for k in system.box.keys:
        assert b[k].dims == ("sample",)
    np.testing.assert_array_equal(sample_points(b), sample_points(a))
    np.testing.assert_array_equal(b["left.fx_scale"].values, d.points(system.box)[:, system.box.index("left.fx_scale")])
    a.close()
    b.close()
    assert (tmp_path / "a.nc").stat().st_size < (tmp_path / "b.nc").stat().st_size - 4096 * 25 * 4


def test_sample_points_of_a_grid_sweep_are_its_flat_points(system):
    d = grid_design(["left.handeye_yaw_deg", "left.depth_scale"], [3, 4])
    ds = run_sweep(system, d, backend="numpy")
    np.testing.assert_array_equal(sample_points(ds), d.points(system.box))
