"""`taskfn tune`'s adaptive law: written for vision-only combinations, a fixed λ with a contact task."""

from types import SimpleNamespace

import pytest

from toolkit.paper.law import adaptive_gain
from toolkit.spec.system_file import load_system
from toolkit.study.options import TuneOptions
from toolkit.study.tune import _adaptive


def _study(system):
    said = []
    return SimpleNamespace(system=system, o=TuneOptions(), progress=said.append), said


def test_vision_only_weights_get_the_adaptive_law_halfway_at_its_error():
    system = load_system()
    st, said = _study(system)
    a = _adaptive(st, {"cover": system.combinations["cover"]}, 0.1)
    assert a["lambda_0"] == 0.1 and a["lambda_inf"] == pytest.approx(0.1 / 4.0)
    # λ′₀ puts λ halfway between λ₀ and λ∞ at ‖e‖∞ = adaptive_half_error (0.02)
    mid = adaptive_gain(0.02, a["lambda_0"], a["lambda_inf"], a["slope_0"])
    assert mid == pytest.approx(0.5 * (a["lambda_0"] + a["lambda_inf"]), rel=1e-12)
    assert not said


def test_a_camera_and_force_combination_gets_a_fixed_gain():
    system = load_system()
    st, said = _study(system)
    assert _adaptive(st, dict(system.combinations), 0.1) is None
    assert len(said) == 1 and "fixed λ" in said[0]
