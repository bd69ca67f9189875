"""Adapter from a design (or system) file to what the simulation needs.

The design file is the contract between analysis and confirmation: the
simulation reads the *estimated* model, the gains, weights, damping,
dead-zones and rates from it, and builds the *truth* of its world by
applying an explicit calibration error to the estimates (the error model
of :mod:`toolkit.paper.subsystem`). ``toolkit.spec.design_file.load_design`` is used when it
exists; until then a system file is read with ``toolkit.spec.system_file.load_system``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import ConfigError
from toolkit.paper.system import Rates, System

#: Calibration error: ``{sensor: {parameter: value}}`` in file units.
Errors = Mapping[str, Mapping[str, float]]


@dataclass(frozen=True, eq=False)
class SimDesign:
    """What the controller is allowed to know, plus where it came from.

    Attributes
    ----------
    system : System
        Estimated sensor models (intrinsics Â, hand-eye eT̂c, eT̂f, targets).
    gain : float
        λ [1/s].
    combinations : dict name → {sensor: κ}
    damping, dead_zone : dict force-sensor name → (6,) array
        B diagonal [N·s/m ×3, N·m·s/rad ×3]; thresholds [N ×3, N·m ×3].
    rates : Rates
    source : str
    """

    system: System
    gain: float
    combinations: dict
    damping: dict
    dead_zone: dict
    rates: Rates
    source: str
    raw: Any = field(default=None, repr=False)
    adaptive: dict | None = None

    def with_gain(self, gain: float) -> SimDesign:
        """The same design with another λ (scenario 4)."""
        return SimDesign(self.system, float(gain), self.combinations, self.damping, self.dead_zone,
                         self.rates, self.source, self.raw, None)

    def weights(self, combination: str) -> dict:
        if combination not in self.combinations:
            raise ConfigError(self.source, f"combinations.{combination}",
                              f"unknown combination (the design has: {', '.join(self.combinations)})")
        return dict(self.combinations[combination])

    # -- truth ----------------------------------------------------------
    def check_errors(self, errors: Errors | None) -> None:
        """Reject unknown sensors / parameters in a calibration error."""
        subs = self.system.subsystems
        for sname, errs in (errors or {}).items():
            if sname not in subs:
                raise ConfigError(None, f"errors.{sname}", f"unknown sensor (expected one of: {', '.join(subs)})")
            for p in errs:
                if p not in subs[sname].errors:
                    raise ConfigError(None, f"errors.{sname}.{p}",
                                      f"unknown error parameter (expected one of: {', '.join(subs[sname].errors)})")

    def true_camera(self, name: str, errors: Errors | None = None) -> dict:
        """True ``A`` (3×3) and ``eTc`` (4×4) of a camera under ``errors``."""
        c = self.system.cameras[name]
        e = (errors or {}).get(name)
        return {"A": np.asarray(c.true_intrinsic_matrix(e), float), "eTc": np.asarray(c.true_eTc(e), float)}

    def true_eTf(self, name: str, errors: Errors | None = None) -> np.ndarray:
        f = self.system.force_sensors[name]
        return np.asarray(f.true_eTf((errors or {}).get(name)), float)


def load_sim_design(path: str | Path | None = None) -> SimDesign:
    """Load a design TOML (or a system TOML; the shipped default when None).

    Raises
    ------
    ConfigError, FileNotFoundError
    """
    try:
        from toolkit.spec.design_file import load_design  # issue 5
    except ImportError:  # pragma: no cover - until the design module lands
        load_design = None
    if load_design is not None:
        d = load_design(path) if path is not None else load_design(_default())
        system = d.system
        forces = system.force_sensors
        damping = {n: np.asarray(_get(d, "damping", n, forces[n].damping), float) for n in forces}
        dead = {n: np.asarray(_get(d, "dead_zone", n, forces[n].dead_zone), float) for n in forces}
        combos = getattr(d, "weights", None) or system.combinations
        return SimDesign(system, float(getattr(d, "gain", system.gain)), dict(combos), damping, dead,
                         getattr(d, "rates", system.rates), str(path or _default()), d,
                         getattr(d, "adaptive", None))
    from toolkit.spec.system_file import load_system

    system = load_system(path)
    forces = system.force_sensors
    return SimDesign(system, system.gain, dict(system.combinations),
                     {n: np.asarray(f.damping, float) for n, f in forces.items()},
                     {n: np.asarray(f.dead_zone, float) for n, f in forces.items()},
                     system.rates, str(system.source), None)


def _default() -> Path:
    from toolkit.spec.system_file import default_system_path

    return default_system_path()


def _get(d: Any, attr: str, name: str, fallback: Any) -> Any:
    m = getattr(d, attr, None)
    if m is None:
        return fallback
    try:
        return m[name]
    except (KeyError, TypeError):
        return fallback
