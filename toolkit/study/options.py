"""The settings of the gain-tuning study (:func:`toolkit.study.tune.tune`).

:class:`TuneOptions` is a frozen dataclass: every setting is a typed field
with its unit, validated when the object is built (an invalid value raises
:class:`toolkit.errors.InputError` naming the option), and a misspelt option
is a ``TypeError`` of the constructor — unknown options cannot exist. Every
value is recorded in the design's ``[assumptions]`` or notes.

Examples
--------
>>> from toolkit.study.options import TuneOptions
>>> opts = TuneOptions(samples=32, lyapunov_samples=0)
>>> opts.samples, opts.gain_margin
(32, 2.0)
>>> opts.replace(gain_margin=3).gain_margin
3.0
>>> TuneOptions(gain_margin=0.5)
Traceback (most recent call last):
...
toolkit.errors.InputError: tune: gain_margin must be ≥ 1, got 0.5
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from toolkit.errors import InputError

__all__ = ["DEFAULTS", "SAMPLING_METHODS", "TuneOptions"]

#: sampling methods of :meth:`toolkit.paper.calibration.ErrorBox.sample`
SAMPLING_METHODS = ("sobol", "lhs", "random")


@dataclass(frozen=True)
class TuneOptions:
    """Settings of :func:`toolkit.study.tune.tune` (all recorded in the design).

    Parameters
    ----------
    samples : int
        Calibration-error samples θ_j of the error box in the design set (plus
        the nominal point and the worst cases); the independent validation set
        has as many, drawn with ``seed + 1``. ``0``: the nominal point only. [-]
    seed : int
        Seed of the sampling (≥ 0). [-]
    method : {"sobol", "lhs", "random"}
        Sampling of the error box (scrambled Sobol by default).
    worst_cases : int
        Local worst-case searches (L-BFGS-B on ``λ_min(sym Σ κ_i M_i)``, eq. 13-14)
        per combination, plus the IPOPT worst cases of :mod:`toolkit.analysis.robust`;
        ``0`` skips them. [-]
    kappa_min : float
        Lower bound of every weight κ_i of a combination (eq. 11), in [0, 1]. [-]
    gain_margin : float
        λ ≤ λ_max / gain_margin, λ_max the multi-rate sampled-data limit (≥ 1). [-]
    damping_margin : float
        Force-axis damping b = damping_margin · b_safe (eq. 26, ≥ 1). [-]
    initial_error_px : float
        Initial feature error of the convergence verdict. [px]
    convergence_px : float
        Feature error counted as converged (0 < convergence_px < initial_error_px). [px]
    friction_spread : float
        Friction coefficient range μ·(1 ± spread) about the system's μ, in [0, 1). [-]
    lyapunov_samples : int
        Worst samples seeding the discrete Lyapunov SDP (``Φ_jᵀ P Φ_j ⪯ r² P``);
        ``0`` skips the certificate (the slowest step). [-]
    kappa_tie : float
        κ within this relative margin of the SDP optimum and closest to the
        system's κ (``0``: the raw optimum). [-]
    compute_delay_steps : int
        Computation delay between taking a measurement and using it. [force ticks T_f]
    adaptive_ratio : float
        λ₀ / λ∞ of the adaptive law (≥ 1). [-]
    adaptive_half_error : float
        ‖e‖∞ at which the adaptive gain is halfway between λ₀ and λ∞ (> 0). [m, rad]
    max_contact_force_N : float
        Largest contact force allowed F_max (quasi-static and impact bounds, > 0). [N]
    position_mismatch_mm : float
        Vision goal beyond the true contact δ (calibration positioning error). [mm]
    approach_error_mm : float | None
        Vision residual e_a along the contact normal at first contact; None:
        the work piece's insertion depth (the residual when the tip reaches the
        top face, :func:`toolkit.analysis.contact_phase.landing`). [mm]
    envelope_lateral_mm : float
        Approach envelope the design must insert from (the ``insertion_<combination>``
        verdict; default Fig. 9's): largest lateral offset of the start. [mm]
    envelope_height_mm : float
        … largest height of the flange's start above its goal. [mm]
    envelope_tilt_deg : float
        … largest tilt of the start. [deg]
    force_margin : float
        λ is chosen so that the impact force ≤ F_max / force_margin (≥ 1). [-]
    """

    samples: int = 256
    seed: int = 0
    method: str = "sobol"
    worst_cases: int = 8
    kappa_min: float = 0.05
    gain_margin: float = 2.0
    damping_margin: float = 2.0
    initial_error_px: float = 50.0
    convergence_px: float = 1.0
    friction_spread: float = 0.5
    lyapunov_samples: int = 8
    kappa_tie: float = 0.01
    compute_delay_steps: int = 0
    adaptive_ratio: float = 4.0
    adaptive_half_error: float = 0.02
    max_contact_force_N: float = 20.0
    position_mismatch_mm: float = 5.0
    approach_error_mm: float | None = None
    force_margin: float = 1.25
    envelope_lateral_mm: float = 40.0
    envelope_height_mm: float = 85.0
    envelope_tilt_deg: float = 6.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                object.__setattr__(self, f.name, _as_int(f.name, value))
            elif f.type == "float":
                object.__setattr__(self, f.name, _as_float(f.name, value))
        if self.method not in SAMPLING_METHODS:
            raise InputError(f"tune: method must be one of {', '.join(SAMPLING_METHODS)}, got {self.method!r}")
        for name in ("samples", "seed", "worst_cases", "lyapunov_samples", "compute_delay_steps"):
            _at_least(name, getattr(self, name), 0)
        for name in ("gain_margin", "damping_margin", "force_margin", "adaptive_ratio"):
            _at_least(name, getattr(self, name), 1)
        if self.approach_error_mm is not None:
            object.__setattr__(self, "approach_error_mm", _as_float("approach_error_mm", self.approach_error_mm))
        for name in ("kappa_tie", "position_mismatch_mm", "envelope_lateral_mm", "envelope_height_mm",
                     "envelope_tilt_deg") + (("approach_error_mm",) if self.approach_error_mm is not None else ()):
            _at_least(name, getattr(self, name), 0)
        for name in ("max_contact_force_N", "adaptive_half_error", "convergence_px"):
            if not getattr(self, name) > 0:
                raise InputError(f"tune: {name} must be > 0, got {getattr(self, name):g}")
        if not 0.0 <= self.kappa_min <= 1.0:
            raise InputError(f"tune: kappa_min must be in [0, 1], got {self.kappa_min:g}")
        if not 0.0 <= self.friction_spread < 1.0:
            raise InputError(f"tune: friction_spread must be in [0, 1), got {self.friction_spread:g}")
        if not self.initial_error_px > self.convergence_px:
            raise InputError(f"tune: initial_error_px must be > convergence_px = {self.convergence_px:g}, "
                             f"got {self.initial_error_px:g}")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TuneOptions:
        """Options from a mapping (e.g. parsed flags or JSON); unknown keys raise :class:`InputError`."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise InputError(f"tune: unknown options {unknown}; known: {sorted(known)}")
        return cls(**values)

    def replace(self, **changes: Any) -> TuneOptions:
        """A copy with some options changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """Every option by name (plain Python values)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"tune: {name} must be an integer, got {value!r}")
    return int(value)


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InputError(f"tune: {name} must be a finite number, got {value!r}")
    return float(value)


def _at_least(name: str, value: float, bound: float) -> None:
    if not value >= bound:
        raise InputError(f"tune: {name} must be ≥ {bound:g}, got {value:g}")


#: the default of every option by name (the values :class:`TuneOptions` () holds)
DEFAULTS: dict[str, Any] = TuneOptions().as_dict()
