"""Scale-out: the same sweep on a Dask cluster equals the serial run; chunks are the unit of work."""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolkit.analysis.sweeps import grid_design, run_sweep, sample_design, summary_of
from toolkit.spec.system_file import load_system


@pytest.fixture(scope="module")
def system():
    return load_system()


@pytest.mark.slow
def test_two_worker_local_cluster_equals_serial(system, tmp_path):
    d = sample_design(20_000, "sobol", seed=8)
    serial = run_sweep(system, d, tmp_path / "serial.nc", chunk=1500, backend="compiled", threads=1)
    dist = run_sweep(system, d, tmp_path / "dask.nc", chunk=1500, backend="compiled", workers=2, processes=False)
    run = json.loads(dist.attrs["run"])
    assert run["workers"] == 2 and run["chunks_computed"] == 14
    for q in ("lambda_min_sym", "min_real_eig"):
        np.testing.assert_array_equal(dist[q].values, serial[q].values)
    assert summary_of(dist) == summary_of(serial)
    serial.close()
    dist.close()


@pytest.mark.slow
def test_resume_on_a_cluster_after_a_serial_start(system, tmp_path):
    d = grid_design(["left.handeye_roll_deg", "right.u0_px"], [40, 30])
    out = tmp_path / "g.nc"
    assert run_sweep(system, d, out, chunk=100, backend="numpy", max_chunks=5) is None
    ds = run_sweep(system, d, out, backend="numpy", resume=True, workers=2, processes=False)
    run = json.loads(ds.attrs["run"])
    assert run["chunks_reused"] == 5 and run["chunks_computed"] == 7
    ref = run_sweep(system, d, None, chunk=100, backend="numpy")
    np.testing.assert_array_equal(ds["min_real_eig"].values, ref["min_real_eig"].values)
    ds.close()


@pytest.mark.slow
def test_existing_scheduler_address(system, tmp_path):
    from dask.distributed import LocalCluster

    d = sample_design(4000, "random", seed=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        ds = run_sweep(system, d, tmp_path / "a.nc", chunk=1000, backend="numpy", scheduler=cluster.scheduler_address)
        assert len(cluster.scheduler.workers) == 2  # the cluster survives: it is not ours to close
    ref = run_sweep(system, d, None, chunk=1000, backend="numpy")
    np.testing.assert_array_equal(ds["lambda_min_sym"].values, ref["lambda_min_sym"].values)
    assert json.loads(ds.attrs["run"])["scheduler"] == cluster.scheduler_address
    ds.close()
