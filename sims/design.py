"""The design as the simulation reads it.

The design file is the contract between analysis and confirmation: the
simulation reads the *estimated* model and the controller's parameters from
it — one :class:`toolkit.paper.ControlLaw` (gain or adaptive law, weights,
damping, dead-zones, rates, interaction choice), the same object the analyses
and ``taskfn check`` read — and builds the *truth* of its world by applying an
explicit calibration error to the estimates (the error model of
:class:`toolkit.paper.CameraSubsystem` / :class:`toolkit.paper.ForceSubsystem`).
A plain system file is read as the design it implies (its own values).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.errors import ConfigError, InputError
from toolkit.paper import ControlLaw, System
from toolkit.spec import Design, default_system_path, load_design

#: attributes of :class:`SimDesign` that read the design's controller (``design.<name>``)
_DESIGN_VIEWS = ("gain", "adaptive", "damping", "dead_zone", "rates")

#: Calibration error: ``{sensor: {parameter: value}}`` in file units.
Errors = Mapping[str, Mapping[str, float]]


@dataclass(frozen=True, eq=False)
class SimDesign:
    """A loaded design and where it came from.

    Attributes
    ----------
    design : toolkit.spec.Design
        The design: ``design.system`` holds the estimated sensor models
        (intrinsics Â, hand-eye eT̂c, eT̂f, targets); ``design.law`` the
        controller's parameters.
    source : str
        The file it was read from.

    ``system``, ``law``, ``gain``, ``adaptive``, ``combinations``,
    ``damping``, ``dead_zone`` and ``rates`` are views of ``design`` (no copies).
    """

    design: Design
    source: str

    @property
    def system(self) -> System:
        return self.design.system

    @property
    def law(self) -> ControlLaw:
        return self.design.law

    @property
    def combinations(self) -> dict[str, dict[str, float]]:
        """``{combination: {sensor: κ}}`` (the law's weight sets)."""
        return self.law.weights

    def __getattr__(self, name: str):
        # gain, adaptive, damping, dead_zone, rates: the design's views of its law
        if name in _DESIGN_VIEWS:
            return getattr(self.design, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def with_gain(self, gain: float) -> SimDesign:
        """The same design with another fixed λ (and no adaptive law)."""
        return SimDesign(self.design.replace(gain=float(gain), adaptive=None), self.source)

    def weights(self, combination: str) -> dict:
        """The weight set ``combination`` ({sensor: κ})."""
        try:
            return self.law.combination(combination)
        except InputError:
            raise ConfigError(self.source, f"combinations.{combination}",
                              f"unknown combination (the design has: {', '.join(self.combinations)})") from None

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
    p = Path(path) if path is not None else default_system_path()
    return SimDesign(load_design(p), str(p))
