"""analyses/domain_2d_vs_25d.py --quick: the 2-D against 2.5-D domain comparison runs as a reader runs it.

Its outputs (Markdown tables, figure, JSON) and the comparison's direction-by-direction numbers: the same
cameras, targets and field of view, so the extents where the targets stay in view agree; the region's test
reaches at least as far for 2.5-D as for 2-D along every rotation axis at θ = 0 (the paper's claim, §4.1.2,
measured: 54 against 28°, 32 against 21°, ≥ 60 against 38°).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NAME = "domain_2d_vs_25d"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("domain")
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "analyses" / f"{NAME}.py"), "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    return r, out


def test_quick_run_writes_its_outputs(quick):
    r, out = quick
    assert r.returncode == 0, r.stderr[-2000:]
    for ext in ("md", "png", "json"):
        assert (out / f"{NAME}.{ext}").stat().st_size > 0
    assert (out / f"{NAME}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / f"{NAME}.md").read_text(encoding="utf-8")
    assert "| rotation about x |" in md and "`left.fx_scale`" in md


def test_same_view_and_larger_25d_rotation_region(quick):
    _, out = quick
    res = json.loads((out / f"{NAME}.json").read_text(encoding="utf-8"))
    by = {d["features"]: d for d in res["domains"] if d["calibration"] == "nominal" and d["output"] == "left"}
    a, b = by["2-D"], by["2.5-D"]
    for axis in ("tx", "ty", "tz", "rx", "ry", "rz"):
        for s in ("-", "+"):
            assert abs(a["region_extent"]["view"][axis][s] - b["region_extent"]["view"][axis][s]) <= 1e-3
    for axis in ("rx", "ry", "rz"):
        for s in ("-", "+"):
            assert b["region_extent"]["condition"][axis][s] >= a["region_extent"]["condition"][axis][s]


def test_bad_grid_is_refused():
    r = subprocess.run([sys.executable, str(ROOT / "analyses" / f"{NAME}.py"), "--grid", "2"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "--grid" in r.stderr and "Traceback" not in r.stderr


def test_eq22_bias_script_quick(tmp_path):
    """analyses/eq22_bias_25d.py --quick: its outputs, b_e = 0 at the goal and ‖b_e‖/‖ê‖ falling along the path."""
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "analyses" / "eq22_bias_25d.py"), "--quick", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "eq22_bias_25d.json").read_text(encoding="utf-8"))
    path = res["worst"]["path_bias_ratio"]
    assert all(b < a for a, b in itertools.pairwise(path)) and path[-1] < 0.02 * max(path[0], 1e-300)
    assert res["goal_E_minus_I"]["max"] > 0            # E_i is M_i at the goal, not I₆, under calibration error
    assert (tmp_path / "eq22_bias_25d.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
