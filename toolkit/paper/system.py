"""A multi-sensor system: the sensors, the calibration-error box, and the controller.

:class:`System` pairs what is fixed about a robot — its cameras and force
sensors with their targets and contacts, and the calibration-error box — with
the controller that runs on it (:class:`toolkit.paper.law.ControlLaw`: λ, κ,
B, dead-zones, rates, interaction choice; the one place these live). It is
the validated content of a system file (:mod:`toolkit.spec.system_file`) or
of a design file's embedded system (:mod:`toolkit.spec.design_file`).

It builds, once, the named CasADi Function that maps a calibration error
``θ`` to every subsystem's ``M_i`` and every combination's ``Σ κ_i M_i``
(eq. 14), and evaluates it in batches.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from toolkit.errors import InputError

from .calibration import ErrorBox
from .combination import closed_loop_matrix
from .law import ControlLaw, Rates
from .subsystem import CameraSubsystem, ForceSubsystem


@dataclass(frozen=True, eq=False)
class System:
    """Everything the analyses need about one robot and its sensors.

    Attributes
    ----------
    name : str
    cameras : dict name → CameraSubsystem
    force_sensors : dict name → ForceSubsystem
    law : ControlLaw
        The controller: gain, weight sets (e.g. ``cover``: two cameras;
        ``insertion``: camera + force), damping, dead-zones, rates,
        interaction choice. ``gain``, ``combinations`` and ``rates`` are
        read-only views of it.
    box : ErrorBox
        The calibration-error space.
    source : str or None
        File it was loaded from; ``source_sha256`` its hash.
    """

    name: str
    cameras: dict[str, CameraSubsystem]
    force_sensors: dict[str, ForceSubsystem]
    law: ControlLaw
    box: ErrorBox
    source: str | None = None
    source_sha256: str | None = None
    raw: dict = field(default_factory=dict, repr=False)

    # -- the controller (views of ``law``) --------------------------------
    @property
    def gain(self) -> float:
        """λ [1/s] (eq. 10)."""
        return self.law.gain

    @property
    def combinations(self) -> dict[str, dict[str, float]]:
        """Named weight sets ``{combination: {sensor: κ}}`` (eq. 5)."""
        return self.law.weights

    @property
    def rates(self) -> Rates:
        return self.law.rates

    def with_law(self, law: ControlLaw) -> System:
        """The same sensors and error box under another controller."""
        missing = [n for n in self.force_sensors if n not in law.damping]
        if missing:
            raise InputError(f"the control law has no damping for force sensor(s) {', '.join(missing)}")
        return dataclasses.replace(self, law=law)

    # -- structure -----------------------------------------------------
    @property
    def subsystems(self) -> dict[str, CameraSubsystem | ForceSubsystem]:
        """All subsystems by name, cameras first (file order)."""
        return {**self.cameras, **self.force_sensors}

    @property
    def has_25d(self) -> bool:
        """Whether a camera servoes 2.5-D features (eq. 18): its margins are the directional test's."""
        return any(c.is_25d for c in self.cameras.values())

    def semidefinite_by_design(self, name: str) -> bool:
        """Whether output ``name`` is a force sensor with a point contact: ``M_f`` of rank 1 (eq. 27), at best
        semidefinite, so what is required of it is ``λ_min(sym M) ≥ 0`` to rounding
        (:data:`~toolkit.paper.positivity.SEMIDEFINITE_RTOL`) and its combinations supply the other directions.
        It holds in eq. 27's set-up (sensor frame at the flange, isotropic force damping, no sensor hand-eye
        error: ``Ŵ⁻¹B⁻¹g ∥ Wᵀg``); an offset or miscalibrated sensor frame makes ``sym M_f`` indefinite, and
        the requirement fails."""
        s = self.subsystems.get(name)
        return s is not None and s.kind == "force" and s.contact.kind == "point"

    def smooth_part(self) -> System:
        """The system without its 2.5-D cameras: the other sensors, the combinations of those only and
        their calibration errors (outputs whose ``M`` is a smooth function of θ; the same parameter keys)."""
        keep_cams = {n: c for n, c in self.cameras.items() if not c.is_25d}
        keep = set(keep_cams) | set(self.force_sensors)
        weights = {c: dict(w) for c, w in self.combinations.items() if set(w) <= keep}
        box = ErrorBox(tuple(p for p in self.box.params if p.sensor in keep))
        return dataclasses.replace(self, cameras=keep_cams, law=dataclasses.replace(self.law, weights=weights),
                                   box=box)

    @property
    def output_names(self) -> list[str]:
        """Names of the matrices the Function returns: sensors, then combinations."""
        return list(self.subsystems) + list(self.combinations)

    def split(self, theta: Any) -> dict[str, dict[str, Any]]:
        """Calibration error ``θ`` (vector, file units) → ``{sensor: {param: value}}``."""
        out: dict[str, dict[str, Any]] = {n: {} for n in self.subsystems}
        for i, p in enumerate(self.box.params):
            out[p.sensor][p.name] = theta[i]
        return out

    def errors_from_dict(self, values: Mapping[str, float]) -> np.ndarray:
        """θ from ``{"sensor.param": value}`` (missing parameters at 0)."""
        th = self.box.nominal()
        for k, v in values.items():
            th[self.box.index(k)] = v
        return th

    # -- the paper's matrices ------------------------------------------
    def subsystem_M(self, name: str, err: Mapping[str, Any] | None = None, cTcstar: Any = None,
                    form: str = "direct") -> Any:
        """``M_i`` of one sensor under this system's controller (eq. 15-17, 26).

        ``err`` is that sensor's calibration error (``{param: value}``);
        ``cTcstar`` a camera pose (cameras only); ``form`` one of the equal
        forms of :meth:`CameraSubsystem.M` (force sensors have one).
        """
        s = self.subsystems[name]
        if s.kind == "camera":
            return s.M(err, cTcstar, interaction=self.law.interaction, form=form)
        return s.M(err, self.law.damping[name])

    def matrices(self, theta: Any, form: str = "direct", outputs: Sequence[str] | None = None) -> dict[str, Any]:
        """``M_i`` for every subsystem and ``Σ κ_i M_i`` for every combination (eq. 14).

        ``form`` selects the algebraically equal form of the camera matrices
        (:meth:`CameraSubsystem.M`); ``outputs`` restricts the result to some
        outputs (and the sensors they need).
        """
        errs = self.split(theta)
        want = list(self.output_names) if outputs is None else list(outputs)
        need = set()
        for o in want:
            need |= set(self.combinations[o]) if o in self.combinations else {o}
        Ms = {n: self.subsystem_M(n, errs[n], form=form) for n in self.subsystems if n in need}
        for cname, w in self.combinations.items():
            if cname in want:
                Ms[cname] = closed_loop_matrix([w[k] for k in w], [Ms[k] for k in w])
        return {n: Ms[n] for n in want}

    @cached_property
    def function(self) -> ca.Function:
        """Named CasADi Function ``theta → (M_<sensor>…, M_<combination>…)``.

        The single place where the symbolic model crosses into numbers.
        """
        theta = ca.SX.sym("theta", self.box.dim)
        Ms = self.matrices(theta)
        names = self.output_names
        outs = [ca.SX(Ms[n]) for n in names]
        return ca.Function("taskfn_M", [theta], outs, ["theta"], [f"M_{n}" for n in names])

    def evaluate(self, thetas: np.ndarray, chunk: int = 4096) -> dict[str, np.ndarray]:
        """All matrices at many calibration errors.

        Parameters
        ----------
        thetas : (N, dim) array, file units
            For a system with 2.5-D cameras: sample rows ``[θ, ξ]`` (N × (dim + 6),
            :func:`toolkit.paper.local25d.sample_rows`), and the matrices are the local Jacobians at the
            flange displacement ``exp(h ξ)`` from the goal (:func:`toolkit.paper.local25d.local_matrices`).
        chunk : int
            Points per mapped call.

        Returns
        -------
        dict name → (N, 6, 6) array.
        """
        thetas = np.atleast_2d(np.asarray(thetas, float))
        if self.has_25d:
            from .local25d import local_matrices

            return local_matrices(self, thetas)
        N = thetas.shape[0]
        names = self.output_names
        out = {n: np.empty((N, 6, 6)) for n in names}
        F = self.function
        fmap = F.map(min(chunk, max(N, 1)), "thread", 2)
        m = fmap.size2_in(0)
        for start in range(0, N, m):
            blk = thetas[start:start + m]
            n = blk.shape[0]
            if n < m:
                blk = np.vstack([blk, np.zeros((m - n, blk.shape[1]))])
            res = fmap(blk.T)
            if not isinstance(res, (list, tuple)):
                res = [res]
            for name, r in zip(names, res):
                a = np.asarray(r.full()).reshape(6, m, 6).transpose(1, 0, 2)
                out[name][start:start + n] = a[:n]
        return out

    # -- the truth under an error (for simulations) --------------------
    def truth(self, theta: Any | None = None) -> dict[str, dict[str, Any]]:
        """True parameters of every sensor at calibration error ``θ``.

        Returns ``{camera: {"A": 3×3, "eTc": 4×4}, force: {"eTf": 4×4, "K": 6×6}}``.
        """
        th = self.box.nominal() if theta is None else np.asarray(theta, float)
        errs = self.split(th)
        out: dict[str, dict[str, Any]] = {}
        for n, c in self.cameras.items():
            out[n] = {"A": np.asarray(c.true_intrinsic_matrix(errs[n])), "eTc": np.asarray(c.true_eTc(errs[n]))}
        for n, f in self.force_sensors.items():
            out[n] = {"eTf": np.asarray(f.true_eTf(errs[n])), "K": np.asarray(f.stiffness(errs[n]))}
        return out
