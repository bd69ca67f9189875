"""Checkpoints: a sweep killed midway resumes, recomputes nothing written, loses and duplicates nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from toolkit.analysis.sweeps import run_sweep, sample_design, summary_of
from toolkit.cli import main
from toolkit.spec.system_file import load_system

N, CHUNK = 48_000, 2_000
ARGS = ["sweep", "--samples", str(N), "--method", "sobol", "--seed", "3", "--chunk", str(CHUNK), "--backend", "casadi",
        "--quiet"]


def _snapshot(parts: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob("chunk_*.npz")}


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_sweep_resumes_without_recomputing(tmp_path, sig):
    out = tmp_path / "r.nc"
    parts = Path(str(out) + ".parts")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[3]))
    proc = subprocess.Popen([sys.executable, "-m", "toolkit", *ARGS, "-o", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.time()
    while len(list(parts.glob("chunk_*.npz"))) < 3:
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < 120
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert not out.exists()
    before = _snapshot(parts)
    n_chunks = N // CHUNK
    assert 3 <= len(before) < n_chunks, "the kill must land midway"
    # a partial resume: one more chunk, the written ones untouched
    system = load_system()
    assert run_sweep(system, sample_design(N, "sobol", 3), out, backend="casadi", resume=True, max_chunks=1) is None
    mid = _snapshot(parts)
    assert len(mid) == len(before) + 1
    assert all(mid[k] == v for k, v in before.items())
    # the CLI resume finishes it
    assert main([*ARGS, "-o", str(out), "--resume"]) == 0
    ds = __import__("toolkit.analysis.sweeps", fromlist=["open_results"]).open_results(out)
    run = json.loads(ds.attrs["run"])
    assert run["chunks_reused"] == len(mid)
    assert run["chunks_computed"] == n_chunks - len(mid)
    assert run["points_computed"] == N - len(mid) * CHUNK
    # nothing lost, nothing duplicated: identical to an uninterrupted run
    ref = run_sweep(system, sample_design(N, "sobol", 3), None, chunk=CHUNK, backend="casadi")
    for q in ("lambda_min_sym", "min_real_eig"):
        np.testing.assert_array_equal(ds[q].values, ref[q].values)
    assert not np.isnan(ds["lambda_min_sym"].values).any()
    from toolkit.analysis.sweeps import sample_points

    np.testing.assert_array_equal(sample_points(ds), sample_design(N, "sobol", 3).points(system.box))
    assert summary_of(ds) == summary_of(ref)
    ds.close()
    assert not parts.exists()
