"""TuneOptions: the study's settings are typed, validated and cannot be misspelt."""

import dataclasses

import pytest

from toolkit.errors import InputError
from toolkit.study.options import DEFAULTS, TuneOptions

#: the documented defaults (docs/tuning.md); the normal force is no longer an option (it follows from the
#: design, toolkit.analysis.contact_phase) and e_a defaults to the work piece's insertion depth (None)
EXPECTED_DEFAULTS = dict(samples=256, seed=0, method="sobol", worst_cases=8, kappa_min=0.05, gain_margin=2.0,
                         damping_margin=2.0, initial_error_px=50.0, convergence_px=1.0,
                         friction_spread=0.5, lyapunov_samples=8, kappa_tie=0.01, compute_delay_steps=0,
                         adaptive_ratio=4.0, adaptive_half_error=0.02, max_contact_force_N=20.0,
                         position_mismatch_mm=5.0, approach_error_mm=None, force_margin=1.25,
                         envelope_lateral_mm=40.0, envelope_height_mm=85.0, envelope_tilt_deg=6.0)


def test_defaults_are_the_documented_ones():
    assert TuneOptions().as_dict() == EXPECTED_DEFAULTS
    assert DEFAULTS == EXPECTED_DEFAULTS
    for k, v in EXPECTED_DEFAULTS.items():
        assert type(getattr(TuneOptions(), k)) is type(v), k


def test_every_option_is_documented_with_a_unit():
    doc = TuneOptions.__doc__
    for f in dataclasses.fields(TuneOptions):
        assert f"    {f.name} : {f.type}" in doc or f"    {f.name} : {{" in doc, f.name
    # one unit in brackets per option (after its description)
    assert doc.count("[") >= len(dataclasses.fields(TuneOptions))


def test_options_are_frozen_and_replace_validates_again():
    o = TuneOptions(samples=16)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.samples = 8
    assert o.replace(seed=3).seed == 3 and o.replace(seed=3).samples == 16
    with pytest.raises(InputError, match="seed must be ≥ 0"):
        o.replace(seed=-1)


def test_numbers_are_coerced_to_the_field_type():
    import numpy as np

    o = TuneOptions(gain_margin=3, samples=np.int64(12))
    assert o.gain_margin == 3.0 and type(o.gain_margin) is float
    assert o.samples == 12 and type(o.samples) is int


@pytest.mark.parametrize("changes, message", [
    ({"samples": -1}, "samples must be ≥ 0, got -1"),
    ({"samples": 2.5}, "samples must be an integer, got 2.5"),
    ({"worst_cases": True}, "worst_cases must be an integer, got True"),
    ({"method": "grid"}, "method must be one of sobol, lhs, random, got 'grid'"),
    ({"gain_margin": 0.5}, "gain_margin must be ≥ 1, got 0.5"),
    ({"damping_margin": 0.99}, "damping_margin must be ≥ 1, got 0.99"),
    ({"force_margin": 0.8}, "force_margin must be ≥ 1, got 0.8"),
    ({"adaptive_ratio": 0.5}, "adaptive_ratio must be ≥ 1, got 0.5"),
    ({"kappa_min": 1.5}, "kappa_min must be in [0, 1], got 1.5"),
    ({"friction_spread": 1.0}, "friction_spread must be in [0, 1), got 1"),
    ({"envelope_height_mm": -1.0}, "envelope_height_mm must be ≥ 0, got -1"),
    ({"max_contact_force_N": 0.0}, "max_contact_force_N must be > 0, got 0"),
    ({"adaptive_half_error": 0.0}, "adaptive_half_error must be > 0, got 0"),
    ({"convergence_px": 60.0}, "initial_error_px must be > convergence_px = 60, got 50"),
    ({"lyapunov_samples": -2}, "lyapunov_samples must be ≥ 0, got -2"),
    ({"compute_delay_steps": -1}, "compute_delay_steps must be ≥ 0, got -1"),
    ({"position_mismatch_mm": float("nan")}, "position_mismatch_mm must be a finite number, got nan"),
    ({"approach_error_mm": "35"}, "approach_error_mm must be a finite number, got '35'"),
])
def test_invalid_values_name_the_option_and_the_expectation(changes, message):
    with pytest.raises(InputError) as exc:
        TuneOptions(**changes)
    assert str(exc.value) == f"tune: {message}"
    assert "\n" not in str(exc.value)


def test_unknown_options_cannot_be_built():
    with pytest.raises(TypeError, match="lyapunov_sample"):
        TuneOptions(lyapunov_sample=0)
    with pytest.raises(InputError, match=r"unknown options \['lyapunov_sample'\]"):
        TuneOptions.from_mapping({"lyapunov_sample": 0})
    assert TuneOptions.from_mapping({"samples": 8}) == TuneOptions(samples=8)
