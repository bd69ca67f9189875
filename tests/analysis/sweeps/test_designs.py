"""Sweep designs: grids like ErrorBox.grid, reproducible chunkable samplers (scipy.stats.qmc)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from toolkit.analysis.sweeps import SweepDesign, grid_design, sample_design
from toolkit.errors import InputError
from toolkit.spec.system_file import load_system


@pytest.fixture(scope="module")
def box():
    return load_system().box


def test_grid_equals_errorbox_grid(box):
    keys = ["left.handeye_yaw_deg", "right.depth_scale", "wrist.stiffness_scale"]
    d = grid_design(keys, [5, 4, 3], fixed={"left.u0_px": 7.0})
    np.testing.assert_array_equal(d.points(box), box.grid(keys, [5, 4, 3], {"left.u0_px": 7.0}))
    assert d.size == 60 and d.shape == (5, 4, 3)


@pytest.mark.parametrize("kind", ["grid", "sobol", "lhs", "random"])
def test_chunks_concatenate_to_the_whole_design(box, kind):
    if kind == "grid":
        d = grid_design(["left.fx_scale", "left.u0_px"], [37, 29])
    else:
        d = sample_design(10000 + 17, kind, seed=5)
    full = d.points(box)
    for step in (1000, 4096, 777):
        parts = np.vstack([d.points(box, s, s + step) for s in range(0, d.size, step)])
        np.testing.assert_array_equal(parts, full)


def test_sobol_is_scipy_scrambled_sobol(box):
    d = sample_design(512, "sobol", seed=9)
    u = qmc.Sobol(d=box.dim, scramble=True, seed=9).random(512)
    np.testing.assert_allclose(d.points(box), box.to_physical(u), rtol=0, atol=1e-15 * 50)


def test_samples_are_seeded_and_inside_the_box(box):
    for kind in ("sobol", "lhs", "random"):
        a = sample_design(2000, kind, seed=1).points(box)
        b = sample_design(2000, kind, seed=1).points(box)
        c = sample_design(2000, kind, seed=2).points(box)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
        assert np.all(a >= box.lo) and np.all(a <= box.hi)


def test_lhs_is_a_latin_hypercube(box):
    n = 200
    p = sample_design(n, "lhs", seed=4).points(box)
    u = (p - box.lo) / (box.hi - box.lo)
    for j in range(box.dim):  # exactly one point per stratum in every dimension
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_subset_sampling_holds_the_others(box):
    d = sample_design(100, "sobol", 0, params=["left.fx_scale", "wrist.stiffness_scale"], fixed={"right.u0_px": 3.0})
    p = d.points(box)
    others = [i for i, k in enumerate(box.keys) if k not in ("left.fx_scale", "wrist.stiffness_scale", "right.u0_px")]
    assert np.all(p[:, others] == 0.0)
    assert np.all(p[:, box.index("right.u0_px")] == 3.0)
    assert SweepDesign.from_dict(d.to_dict()) == d


def test_design_errors(box):
    with pytest.raises(InputError, match="unknown error parameter"):
        grid_design(["left.nope"], [3]).validate(box)
    with pytest.raises(InputError, match="counts"):
        SweepDesign("grid", ("left.fx_scale",), (3, 4)).validate(box)
    with pytest.raises(InputError, match="both varied and fixed"):
        grid_design(["left.fx_scale"], [3], fixed={"left.fx_scale": 0.1}).validate(box)
    with pytest.raises(InputError, match="sampling method"):
        sample_design(10, "halton")
    with pytest.raises(InputError, match="Latin hypercube"):
        sample_design(10**8, "lhs").validate(box)
    for method in ("sobol", "lhs", "random"):   # before any file is written (numpy would raise a ValueError)
        with pytest.raises(InputError, match=r"^seed must be an integer ≥ 0, got -1$"):
            sample_design(10, method, seed=-1).validate(box)
