"""Shared fixtures of the certification tests."""

import numpy as np
import pytest


@pytest.fixture
def random_cells():
    """``cells(lo, hi, n, rng) → (c, r)``: ``n`` cells inside ``[lo, hi]`` with half-widths from 1 % of the box
    to the whole box (log-uniform, per dimension ½ to 1 of that) and centres anywhere the cell fits."""

    def cells(lo, hi, n, rng):
        frac = np.exp(rng.uniform(np.log(0.01), 0.0, (n, 1))) * rng.uniform(0.5, 1.0, (n, lo.size))
        r = 0.5 * (hi - lo) * frac
        return lo + r + rng.random((n, lo.size)) * (hi - lo - 2 * r), r, frac

    return cells
