"""The visual-servoing convergence domain (§4.1.1; 2-D points and 2.5-D features), estimated numerically.

§4.1.1: "the stability domain of the two-dimensional visual servoing is not
analytically known". Here it is estimated for a camera or a combination of
cameras, at a given calibration error θ (2.5-D cameras: ``M`` is the derivative
of their task, and where its expression has none the directional test is used,
:meth:`PoseModel.directional_rows`; the region's test can also be ``êᵀMê ≥
margin‖ê‖²``, ``condition="decrease"``):

1. **Current poses.** The end effector is displaced from its desired pose by
   ``e*Te = (t, θu)`` (translation [mm], rotation vector [deg], in the desired
   end-effector frame); each camera moves rigidly with its *true* hand-eye
   pose, so ``cTc* = eTc⁻¹ · e*Te⁻¹ · eTc``. ``M(pose) = Σ κ_i Ŵ_i⁻¹ L̂_i*⁺
   D_A L_i(s, z) W_i`` uses the interaction matrix of the current pose and
   the controller's ``L̂`` (the design's interaction choice; ``System.subsystem_M(name, err, cTcstar=…)``).
2. **Region** ``R = {pose : λ_min(sym M(pose)) ≥ margin}``, restricted to
   poses where every point is in front of the camera (``z > Z_MIN``) and
   inside the image (the field of view); on 2-D slices, the connected
   component that contains the goal.
3. **Level set.** ``V = ‖ê‖²`` decreases wherever ``sym M > 0``
   (``dV/dt = −2λ êᵀ M ê``). With ``c* = inf ‖ê‖`` over the poses that fail
   (condition or field of view, or the edge of the search range), the
   component of ``{‖ê‖ < c*}`` that contains the goal lies in ``R``: it is the
   estimated domain of convergence. ``c*`` is found by multistart IPOPT
   (``min ‖ê‖² s.t. xᵀ M x ≤ margin, ‖x‖ = 1``) and by samples — found,
   not proven.
4. **Extents** of that level set along each axis (mm, deg), and over sampled
   directions: pure translations, pure rotations, combined.
5. **Local minima** (§3: ``ê = 0`` with ``ê_i ≠ 0``, or a single camera
   with ``ê = 0`` away from the goal): multistart ``min ‖ê‖²``; roots away
   from the goal are flagged, with whether they lie in the region and in the
   estimated domain.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from toolkit.errors import InputError
from toolkit.models import camera as cam
from toolkit.models.geometry import angvec2r, homogeneous, transform_point
from toolkit.paper.combination import closed_loop_matrix
from toolkit.paper.positivity import DEFAULT_MARGIN, check_margin, holds
from toolkit.paper.positivity import sym as sym_part
from toolkit.paper.system import System

MM = 1e-3
DEG = np.pi / 180.0
#: points closer than this to the camera plane count as lost [m]
Z_MIN = 0.05
#: default half-ranges of the search: translations [mm], rotations [deg]
DEFAULT_T_RANGE_MM = 250.0
DEFAULT_R_RANGE_DEG = 60.0
#: default 2-D slices (axis names: tx ty tz [mm], rx ry rz [deg])
DEFAULT_SLICES = (("tx", "ty"), ("tz", "rz"), ("tx", "ry"), ("ty", "rx"), ("rx", "ry"))
AXES = ("tx", "ty", "tz", "rx", "ry", "rz")
#: an equilibrium: ‖ê‖ below this (task-function units)
EQ_TOL = 1e-8
#: the region's tests (convergence_domain)
CONDITIONS = ("sym", "decrease")
#: below this conditioning of a 2.5-D task's expression, the region's test at a pose is the directional one
#: (PoseModel.directional_rows; toolkit.models.homography.features_25d_expr) [-]
COND_MIN = 1e-8
#: random unit twists (after the 12 axes) of the directional test at such a pose (the report's number)
DIRECTIONAL_DIRECTIONS = 64
#: one-sided step of the directional test at such a pose [m, rad]: near a kink the difference quotient moves
#: with h (on the approach axis with fx +8 %, u0 +10 px: −3.69 at 1e-7, −3.66 at 1e-6, −2.9 at 1e-5); the
#: expression's values there are good to ≈ 1e-10 (a square root of a rounded minor), ≈ 1e-4 at this step
DIRECTIONAL_STEP = 1e-6
#: scan points of a ray before its bisection
RAY_POINTS = 200
#: an equilibrium this close to the goal is the goal [mm or deg]
GOAL_TOL = 1e-3


def _axis_scale(axis: str) -> float:
    return MM if axis.startswith("t") else DEG


class PoseModel:
    """Named CasADi Function of the current pose for one output at one calibration error.

    ``domain_<output>: p (6: t [m], θu [rad]) → M (6×6), e_hat (6), e_parts (6k),
    uv (2P, true pixels), z (P, depths [m])``. ``weights`` (camera → κ) replaces the output's own weights (a
    combination's cameras without its force sensor; ``output`` then only names the Function): used as given,
    not normalised, zeros allowed.
    """

    def __init__(self, system: System, output: str, theta: np.ndarray, condition: str = "sym",
                 weights: dict[str, float] | None = None):
        if condition not in CONDITIONS:
            raise InputError(f"domain: condition must be one of {', '.join(CONDITIONS)}, got {condition!r}")
        self.condition = condition
        if weights is not None:     # the cameras of a combination with a force sensor (the contact phase's approach)
            if not weights or any(n not in system.cameras for n in weights):
                raise InputError(f"domain: weights must name cameras only, got {', '.join(weights) or 'none'}")
            weights = {n: float(k) for n, k in weights.items()}
        elif output in system.cameras:
            weights = {output: 1.0}
        elif output in system.combinations and all(k in system.cameras for k in system.combinations[output]):
            weights = dict(system.combinations[output])
        else:
            raise InputError(
                f"domain: {output!r} is not a camera or a combination of cameras "
                f"(the convergence domain of §4.1.1 is defined over camera poses); cameras: {', '.join(system.cameras)}"
            )
        self.system, self.output, self.weights = system, output, weights
        self.theta = np.asarray(theta, float)
        errs = system.split(self.theta)
        p = ca.SX.sym("p", 6)
        eTe = homogeneous(angvec2r(p[3:6]), p[0:3])  # e*Te: current end effector in the desired one
        Ms, es, uvs, zs, conds = [], [], [], [], []
        for name in weights:
            c = system.cameras[name]
            err = {k: float(v) for k, v in errs[name].items()}
            cTcs = c.desired_in_current(err, eTe)
            Ms.append(system.subsystem_M(name, err, cTcstar=cTcs))
            es.append(c.task_function(err, cTcstar=cTcs, interaction=system.law.interaction))
            if c.is_25d:
                conds.append(c.conditioning_25d(err, cTcs))
            A = np.asarray(c.true_intrinsic_matrix(err), float)
            for P in c.desired_points_camera():
                Pc = transform_point(cTcs, ca.DM(P))
                uvs.append(cam.normalized_to_pixel(ca.DM(A), cam.project(Pc)))
                zs.append(Pc[2])
        M = closed_loop_matrix(list(weights.values()), Ms)
        e = sum((w * e_ for w, e_ in zip(weights.values(), es)), ca.SX.zeros(6, 1))
        self.sizes = [tuple(system.cameras[n].image_size) for n in weights for _ in range(system.cameras[n].n_points)]
        self.p = p
        self.M = M
        self.e = e
        self.parts = es
        #: the named Function (the single crossing into numbers)
        cond = ca.mmin(ca.vertcat(*conds)) if conds else ca.SX(1.0)
        self.function = ca.Function(
            f"domain_{output}", [p], [M, e, ca.vertcat(*es), ca.vertcat(*uvs), ca.vertcat(*zs), cond],
            ["p"], ["M", "e_hat", "e_parts", "uv", "z", "cond"],
        )
        #: ê alone (the directional rows' one-sided differences need no M)
        self.task_function = ca.Function(f"domain_task_{output}", [p], [e], ["p"], ["e_hat"])
        self._maps: dict = {}
        #: a 2.5-D camera is involved: M where the expression has no derivative is its directional limit
        self.has_25d = any(system.cameras[n].is_25d for n in weights)

    def directional_rows(self, P: np.ndarray, E: np.ndarray) -> np.ndarray:
        """``μ`` at poses ``P`` (n × 6, SI; ``E`` their ``ê``) where a 2.5-D task's expression has no reliable
        derivative.

        Where :func:`toolkit.models.homography.features_25d_expr`'s conditioning is below
        :data:`COND_MIN` (the goal, where the homography is ``I``; two equal singular values; a minor of the
        decomposition at 0, which on a fronto-parallel target holds on whole planes of poses: the
        translations parallel to the target, the approach along its normal, the tx–ry slice) the measured
        features of a camera with an intrinsic error are in general not differentiable, and the
        expression's derivative, kept finite by the floors of its square roots, is not reliable. There the
        one-sided derivative ``g(ξ) = (ê(p·exp(hξ)) − ê(p))/h`` of the task's values is used
        (``h`` = :data:`DIRECTIONAL_STEP`; the expression's values are accurate there, its derivative is not): with the condition ``sym``, the smallest ``ξᵀ g(ξ)`` over
        :data:`DIRECTIONAL_DIRECTIONS` + 12 unit twists (as ``λ_min(sym M)`` is over all unit vectors; over a finite set it is an upper bound of the
        true minimum, e.g. 0.859 over 32 twists against 0.817 over 1500 at the goal with fx +8 %, u0 +10 px); with
        ``decrease``, ``ξᵀ g(ξ)`` along the motion ``ξ = −ê/‖ê‖`` of the loop ``v = −λ ê``, the exact
        condition for ``V = ‖ê‖²`` to decrease at that pose (``V̇ = −2λ‖ê‖² ξᵀ g(ξ)``), and the smallest
        over the twists at the goal (``ê = 0``). (Checked against one-sided differences of the controller's
        numeric pipeline in tests/analysis/robust/test_domain_25d.py.)
        """
        from toolkit.analysis.directional import unit_directions

        STEP = DIRECTIONAL_STEP
        P = np.atleast_2d(np.asarray(P, float))
        E = np.atleast_2d(np.asarray(E, float))
        D = unit_directions(DIRECTIONAL_DIRECTIONS)
        ne = np.linalg.norm(E, axis=1)
        along = (self.condition == "decrease") & (ne > 0) & np.any(P, axis=1)
        # the twists tried per pose: the motion's direction, or all of D
        xis = [(-E[i] / ne[i])[None, :] if along[i] else D for i in range(len(P))]
        counts = np.array([len(x) for x in xis])
        X = np.vstack(xis)
        base = np.repeat(P, counts, axis=0)
        Rb = Rotation.from_rotvec(base[:, 3:])
        Q = np.hstack([base[:, :3] + Rb.apply(STEP * X[:, :3]),
                       (Rb * Rotation.from_rotvec(STEP * X[:, 3:])).as_rotvec()])   # p · exp(hξ), first order
        g = (self.task(Q) - np.repeat(E, counts, axis=0)) / STEP
        vals = np.einsum("ij,ij->i", X, g)
        vals = np.where(np.isfinite(vals), vals, -np.inf)
        return np.minimum.reduceat(vals, np.r_[0, np.cumsum(counts)[:-1]])

    def _mapped(self, f: ca.Function, N: int, chunk: int) -> tuple[ca.Function, int]:
        """``f`` mapped over a block of poses (2 threads) of the power of two ≥ N (at most ``chunk``), cached."""
        m = int(min(chunk, max(16, 1 << (max(N, 1) - 1).bit_length())))
        key = (f.name(), m)
        if key not in self._maps:
            self._maps[key] = f.map(m, "thread", 2)
        return self._maps[key], m

    def task(self, P: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """``ê`` at poses ``P`` (N × 6, SI), without ``M`` (its own, smaller Function)."""
        P = np.atleast_2d(np.asarray(P, float))
        N = P.shape[0]
        F, m = self._mapped(self.task_function, N, chunk)
        out = np.empty((N, 6))
        for s in range(0, N, m):
            blk = P[s:s + m]
            nb = blk.shape[0]
            if nb < m:
                blk = np.vstack([blk, np.zeros((m - nb, 6))])
            out[s:s + nb] = np.asarray(F(blk.T).full()).T[:nb]
        return out

    def _raw(self, P: np.ndarray, chunk: int = 2048) -> dict[str, np.ndarray]:
        """The Function's outputs at poses ``P`` (N × 6, SI)."""
        P = np.atleast_2d(np.asarray(P, float))
        N = P.shape[0]
        F, m = self._mapped(self.function, N, chunk)
        k = len(self.weights)
        npts = len(self.sizes)
        out = {"M": np.empty((N, 6, 6)), "e_hat": np.empty((N, 6)), "e_parts": np.empty((N, 6 * k)),
               "uv": np.empty((N, 2 * npts)), "z": np.empty((N, npts)), "cond": np.empty(N)}
        for s in range(0, N, m):
            blk = P[s:s + m]
            nb = blk.shape[0]
            if nb < m:
                blk = np.vstack([blk, np.zeros((m - nb, 6))])
            r = F(blk.T)
            out["M"][s:s + nb] = np.asarray(r[0].full()).reshape(6, m, 6).transpose(1, 0, 2)[:nb]
            out["e_hat"][s:s + nb] = np.asarray(r[1].full()).T[:nb]
            out["e_parts"][s:s + nb] = np.asarray(r[2].full()).T[:nb]
            out["uv"][s:s + nb] = np.asarray(r[3].full()).T[:nb]
            out["z"][s:s + nb] = np.asarray(r[4].full()).T[:nb]
            out["cond"][s:s + nb] = np.asarray(r[5].full()).reshape(-1)[:nb]
        return out

    def evaluate(self, P: np.ndarray, chunk: int = 2048) -> dict[str, np.ndarray]:
        """All outputs at poses ``P`` (N × 6, SI) plus ``lam`` (the region's test: λ_min sym M, or êᵀMê/‖ê‖²),
        ``valid`` (FOV and finite values), ``in_view``, ``cond`` and ``directional`` (the rows of
        :meth:`directional_rows`, whose ``M`` is replaced by ``μ I`` so that both tests read ``μ`` from it: it
        is not a Jacobian there)."""
        P = np.atleast_2d(np.asarray(P, float))
        N = P.shape[0]
        out = self._raw(P, chunk)
        bad = np.flatnonzero(~np.isfinite(out["M"]).all(axis=(1, 2)) | (out["cond"] < COND_MIN)) if self.has_25d else []
        if len(bad):    # the directional test there; M := μ I, so that both conditions read μ from it
            mu = np.clip(self.directional_rows(P[bad], out["e_hat"][bad]), -1e12, 1e12)   # −∞: no finite value
            out["M"][bad] = mu[:, None, None] * np.eye(6)
        with np.errstate(invalid="ignore", divide="ignore"):
            Mz = np.nan_to_num(out["M"], nan=0.0)
            out["lam"] = np.linalg.eigvalsh(sym_part(Mz))[:, 0]
            if self.condition == "decrease":     # êᵀMê/‖ê‖², and λ_min(sym M) at the goal
                ee = np.einsum("ni,ni->n", out["e_hat"], out["e_hat"])
                q = np.einsum("ni,nij,nj->n", out["e_hat"], Mz, out["e_hat"]) / np.where(ee > 0, ee, 1.0)
                out["lam"] = np.where(ee > 0, q, out["lam"])
            W = np.array([w for w, _ in self.sizes], float)
            H = np.array([h for _, h in self.sizes], float)
            u, v = out["uv"][:, 0::2], out["uv"][:, 1::2]
            in_view = (out["z"] > Z_MIN).all(axis=1) & (u >= 0).all(axis=1) & (u <= W).all(axis=1) & (v >= 0).all(axis=1) & (v <= H).all(axis=1)
            valid = in_view & np.isfinite(out["M"]).all(axis=(1, 2)) & np.isfinite(out["e_hat"]).all(axis=1)
        out["lam"] = np.where(np.isfinite(out["M"]).all(axis=(1, 2)), out["lam"], -np.inf)
        out["directional"] = np.zeros(N, bool)
        out["directional"][bad] = True
        out["valid"] = valid
        out["in_view"] = in_view
        out["norm_e"] = np.linalg.norm(out["e_hat"], axis=1)
        return out


def _to_si(x: np.ndarray) -> np.ndarray:
    """Poses in (mm, deg) → (m, rad)."""
    return np.asarray(x, float) * np.array([MM] * 3 + [DEG] * 3)


def _to_user(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, float) / np.array([MM] * 3 + [DEG] * 3)


@dataclass(frozen=True)
class Slice:
    """A 2-D slice of poses (the other four coordinates at 0).

    ``lam``, ``norm_e`` (n × n), ``valid``, ``region`` (component of the goal),
    ``domain`` (``‖ê‖ < c*`` inside the region's goal component); axes in mm / deg.
    """

    axes: tuple
    x: np.ndarray
    y: np.ndarray
    lam: np.ndarray
    norm_e: np.ndarray
    valid: np.ndarray
    region: np.ndarray
    domain: np.ndarray

    def as_dict(self, grids: bool = False) -> dict:
        d = {
            "axes": list(self.axes),
            "units": ["mm" if a.startswith("t") else "deg" for a in self.axes],
            "region_fraction": float(self.region.mean()),
            "domain_fraction": float(self.domain.mean()),
        }
        if grids:
            d.update({"x": self.x.tolist(), "y": self.y.tolist(), "lam": self.lam.tolist(), "norm_e": self.norm_e.tolist(),
                      "valid": self.valid.tolist(), "region": self.region.tolist(), "domain": self.domain.tolist()})
        return d


@dataclass(frozen=True)
class Domain:
    """Estimated convergence domain of one output at one calibration error.

    Attributes
    ----------
    output : str
    theta : dict key → value (file units), the non-zero calibration errors
    margin : float
    c_star : float
        Level ``‖ê‖ < c*`` of the domain (task-function units: m and rad mixed, eq. 6).
    c_star_source : str
        What limits it: ``"condition"`` (NLP), ``"field_of_view"``, ``"search_range"``.
    failing_pose : dict
        The pose that sets ``c*`` (mm, deg).
    axis_extent : dict axis → {"-": value, "+": value}
        Extent of the level set along each axis (mm or deg).
    translation_radius_mm, rotation_radius_deg : float
        Smallest extent over sampled pure-translation / pure-rotation directions.
    combined_factor : float
        Every sampled direction stays in the domain up to
        ``(‖t‖/ρ_t)² + (‖θu‖/ρ_r)² ≤ α²``.
    local_minima : list of dict
        Roots of ``ê`` away from the goal.
    slices : tuple of Slice
    condition : str
        The region's test (``sym`` or ``decrease``, :func:`convergence_domain`).
    region_extent : dict {"condition", "view"} → axis → {"-": value, "+": value}
        How far along each axis from the goal the condition holds and the targets stay in view (mm or
        deg), without the level set (:func:`_region_extent`).
    """

    output: str
    theta: dict
    margin: float
    c_star: float
    c_star_source: str
    failing_pose: dict
    axis_extent: dict
    translation_radius_mm: float
    rotation_radius_deg: float
    combined_factor: float
    local_minima: list
    t_range_mm: float
    r_range_deg: float
    slices: tuple = field(repr=False)
    time_s: float = 0.0
    condition: str = "sym"
    region_extent: dict = field(default_factory=dict)

    def as_dict(self, grids: bool = False) -> dict:
        return {
            "output": self.output,
            "theta": self.theta,
            "margin": self.margin,
            "label": "estimated (grids, sampled directions, multistart NLP), not proven",
            "c_star": self.c_star,
            "c_star_unit": "norm of ê (m and rad mixed, eq. 6)",
            "c_star_source": self.c_star_source,
            "failing_pose": self.failing_pose,
            "condition": self.condition,
            "axis_extent": self.axis_extent,
            "region_extent": self.region_extent,
            "axis_units": {a: ("mm" if a.startswith("t") else "deg") for a in AXES},
            "translation_radius_mm": self.translation_radius_mm,
            "rotation_radius_deg": self.rotation_radius_deg,
            "combined_factor": self.combined_factor,
            "local_minima": self.local_minima,
            "search_range": {"translation_mm": self.t_range_mm, "rotation_deg": self.r_range_deg},
            "slices": [s.as_dict(grids) for s in self.slices],
            "time_s": self.time_s,
        }


def _fails(ev: dict, margin: float) -> np.ndarray:
    return ~(ev["valid"] & holds(ev["lam"], margin))


#: offset of the NLP starts of a 2.5-D output from the grid poses, which lie on the sets where the task's
#: expression has no reliable derivative (PoseModel.directional_rows) [m, rad]
NLP_START_OFFSET = 1e-6


def _nlp_starts(model: PoseModel, seeds: np.ndarray) -> np.ndarray:
    """The NLP starts: the seeds, moved off the non-differentiable sets for a 2.5-D output."""
    seeds = np.atleast_2d(np.asarray(seeds, float))
    if not model.has_25d:
        return seeds
    return seeds + NLP_START_OFFSET * np.array([1.0, -0.7, 0.4, 0.9, -0.5, 0.3])


def _c_star_nlp(model: PoseModel, seeds: np.ndarray, margin: float, lim: np.ndarray) -> tuple[float, np.ndarray | None]:
    """min ‖ê(p)‖² s.t. xᵀ M(p) x ≤ margin, ‖x‖ = 1 (``sym``) or êᵀMê ≤ margin‖ê‖² (``decrease``), |p| ≤ lim
    (SI), from seeds; re-verified."""
    # show_eval_warnings: a 2.5-D task's derivative can be NaN or meaningless on its non-differentiable sets
    # (PoseModel.directional_rows), which an iterate can reach; IPOPT then shortens the step, and the result is
    # re-verified with evaluate() below
    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 150,
            "show_eval_warnings": not model.has_25d}
    if model.condition == "decrease":       # êᵀMê ≤ margin ‖ê‖² (the ratio keeps IPOPT off the goal)
        ee = ca.dot(model.e, model.e)
        nlp = {"x": model.p, "f": ee, "g": ca.mtimes([model.e.T, model.M, model.e]) / (ee + 1e-300) - margin}
        S = ca.nlpsol(f"domain_cstar_{model.output}", "ipopt", nlp, opts)
    else:
        x = ca.SX.sym("x", 6)
        nlp = {"x": ca.vertcat(model.p, x), "f": ca.dot(model.e, model.e),
               "g": ca.vertcat(ca.mtimes([x.T, model.M, x]) - margin, ca.dot(x, x))}
        S = ca.nlpsol(f"domain_cstar_{model.output}", "ipopt", nlp, opts)
    best, arg = np.inf, None
    for p0 in _nlp_starts(model, seeds):
        try:
            if model.condition == "decrease":
                r = S(x0=p0, lbx=-lim, ubx=lim, lbg=-np.inf, ubg=0.0)
            else:
                _, V = np.linalg.eigh(sym_part(np.nan_to_num(model.evaluate(p0[None])["M"][0], nan=0.0)))
                r = S(x0=np.r_[p0, V[:, 0]], lbx=np.r_[-lim, -2 * np.ones(6)], ubx=np.r_[lim, 2 * np.ones(6)],
                      lbg=[-np.inf, 1.0], ubg=[0.0, 1.0])
        except RuntimeError:
            continue
        p = np.clip(np.asarray(r["x"]).reshape(-1)[:6], -lim, lim)
        chk = model.evaluate(p[None])
        if chk["lam"][0] <= margin + 1e-9 and chk["norm_e"][0] < best:  # re-verified in numpy
            best, arg = float(chk["norm_e"][0]), p
    return best, arg


def _ray_exit(model: PoseModel, dirs: np.ndarray, smax: float, c: float, margin: float, n: int | None = None,
              fails=None) -> np.ndarray:
    """First s along each direction (SI, unit scale) where ‖ê‖ ≥ c or the pose fails; refined by bisection.

    ``n`` scan points (default :data:`RAY_POINTS`); ``fails``:
    ``ev ↦ bool array`` (default: the condition or the field of view, :func:`_fails`)."""
    n = RAY_POINTS if n is None else int(n)
    if fails is None:
        def fails(ev):
            return _fails(ev, margin)
    s = np.linspace(0.0, smax, n + 1)[1:]
    P = (dirs[:, None, :] * s[None, :, None]).reshape(-1, 6)
    ev = model.evaluate(P)
    out_ = (ev["norm_e"] >= c) | fails(ev)
    out_ = out_.reshape(len(dirs), n)
    first = np.where(out_.any(axis=1), out_.argmax(axis=1), n)
    lo = np.where(first > 0, s[np.clip(first - 1, 0, n - 1)], 0.0)
    hi = np.where(first < n, s[np.clip(first, 0, n - 1)], np.inf)
    fin = np.isfinite(hi)
    for _ in range(30):
        if not fin.any():
            break
        mid = 0.5 * (lo + np.where(fin, hi, lo))
        ev = model.evaluate(dirs[fin] * mid[fin, None])
        bad = (ev["norm_e"] >= c) | fails(ev)
        h2, l2 = hi[fin], lo[fin]
        h2 = np.where(bad, mid[fin], h2)
        l2 = np.where(bad, l2, mid[fin])
        hi[fin], lo[fin] = h2, l2
    return np.where(fin, lo, smax)


def _local_minima(model: PoseModel, seeds: np.ndarray, lim: np.ndarray, margin: float, c_star: float) -> list[dict]:
    nlp = {"x": model.p, "f": ca.dot(model.e, model.e)}
    S = ca.nlpsol(f"domain_roots_{model.output}", "ipopt", nlp, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                                                                 "ipopt.max_iter": 200, "ipopt.tol": 1e-14,
                                                                 "show_eval_warnings": not model.has_25d})
    found: list[np.ndarray] = []
    out = []
    for p0 in _nlp_starts(model, seeds):
        try:
            r = S(x0=p0, lbx=-lim, ubx=lim)
        except RuntimeError:
            continue
        p = np.asarray(r["x"]).reshape(-1)
        ev = model.evaluate(p[None])
        ne = float(ev["norm_e"][0])
        u = _to_user(p)
        if ne > EQ_TOL or np.max(np.abs(u)) < GOAL_TOL:
            continue
        if any(np.max(np.abs(u - q)) < 1e-2 for q in found):
            continue
        found.append(u)
        parts = ev["e_parts"][0].reshape(-1, 6)
        # in the estimated domain: the segment from the goal stays below c*
        seg = model.evaluate(np.linspace(0, 1, 101)[:, None] * p[None])
        in_dom = bool(((seg["norm_e"] < c_star) & ~_fails(seg, margin)).all())
        out.append({
            "pose": {a: float(v) for a, v in zip(AXES, u)},
            "norm_e_hat": ne,
            "norm_e_parts": [float(np.linalg.norm(q)) for q in parts],
            "lambda_min_sym": float(ev["lam"][0]),
            "in_region": bool(ev["valid"][0] and holds(ev["lam"][0], margin)),
            "in_domain": in_dom,
        })
    return out


def _sample_poses(model: PoseModel, slices, lim_user: np.ndarray, n_grid: int, rng: np.random.Generator):
    """The 2-D slice grids and 4000 random 6-D poses: ``(grids, R6, ev6, (P, ‖ê‖, λ, valid) of all)``."""
    grids = []
    pts_all, ev_all = [], []
    for a, b in slices:
        ia, ib = AXES.index(a), AXES.index(b)
        x = np.linspace(-lim_user[ia], lim_user[ia], n_grid)
        y = np.linspace(-lim_user[ib], lim_user[ib], n_grid)
        X, Y = np.meshgrid(x, y, indexing="ij")
        U = np.zeros((X.size, 6))
        U[:, ia], U[:, ib] = X.ravel(), Y.ravel()
        ev = model.evaluate(_to_si(U))
        grids.append((a, b, x, y, ev))
        pts_all.append(U)
        ev_all.append(ev)
    R6 = rng.uniform(-1, 1, (4000, 6)) * lim_user
    ev6 = model.evaluate(_to_si(R6))
    evs = [*ev_all, ev6]
    samples = (np.vstack([*pts_all, R6]), np.concatenate([e["norm_e"] for e in evs]),
               np.concatenate([e["lam"] for e in evs]), np.concatenate([e["valid"] for e in evs]))
    return grids, R6, ev6, samples


def _c_star(model: PoseModel, samples, margin: float, lim: np.ndarray, lim_user: np.ndarray, n_starts: int,
            rng: np.random.Generator) -> tuple[float, np.ndarray, str]:
    """``c*``: the smallest ‖ê‖ where the condition (NLP), the field of view or the search range fails."""
    P_all, ne_all, lam_all, val_all = samples
    cond_fail = val_all & ~holds(lam_all, margin)
    cands = []
    if cond_fail.any():
        idx = np.flatnonzero(cond_fail)
        order = idx[np.argsort(ne_all[idx])][:n_starts]
        c_nlp, p_nlp = _c_star_nlp(model, _to_si(P_all[order]), margin, lim)
        j = order[0]
        cands.append((float(ne_all[j]), P_all[j], "condition"))
        if p_nlp is not None:
            cands.append((c_nlp, _to_user(p_nlp), "condition"))
    fov = ~val_all & np.isfinite(ne_all)     # poses where ê is undefined (2.5-D: past the plane) lie beyond these
    if fov.any():
        j = np.flatnonzero(fov)[np.argmin(ne_all[fov])]
        cands.append((float(ne_all[j]), P_all[j], "field_of_view"))
    F = rng.uniform(-1, 1, (4000, 6))
    k = rng.integers(0, 6, 4000)
    F[np.arange(4000), k] = np.sign(F[np.arange(4000), k])
    F *= lim_user
    evF = model.evaluate(_to_si(F))
    j = int(np.nanargmin(evF["norm_e"]))
    cands.append((float(evF["norm_e"][j]), F[j], "search_range"))
    return min(cands, key=lambda c: c[0])


def _slice_domain(grid, c_star: float, margin: float, n_grid: int) -> Slice:
    """One 2-D slice: the region (goal component of the condition) and the domain (‖ê‖ < c* inside it)."""
    a, b, x, y, ev = grid
    ok = (ev["valid"] & holds(ev["lam"], margin)).reshape(n_grid, n_grid)
    lab, _ = ndimage.label(ok)
    mid = n_grid // 2
    region = lab == lab[mid, mid] if ok[mid, mid] else np.zeros_like(ok)
    inside = (ev["norm_e"] < c_star).reshape(n_grid, n_grid) & region
    lab2, _ = ndimage.label(inside)
    dom = lab2 == lab2[mid, mid] if inside[mid, mid] else np.zeros_like(inside)
    return Slice((a, b), x, y, ev["lam"].reshape(n_grid, n_grid), ev["norm_e"].reshape(n_grid, n_grid),
                 ev["valid"].reshape(n_grid, n_grid), region, dom)


def _extents(model: PoseModel, c_star: float, margin: float, lim: np.ndarray, lim_user: np.ndarray,
             t_range_mm: float, r_range_deg: float, n_dirs: int, rng: np.random.Generator):
    """Domain extents: per axis, the translation/rotation radii and the combined 6-D factor."""
    axis_extent = {}
    ext_pos = _ray_exit(model, np.eye(6) * _to_si(lim_user)[None, :], 1.0, c_star, margin)
    ext_neg = _ray_exit(model, -np.eye(6) * _to_si(lim_user)[None, :], 1.0, c_star, margin)
    for i, a in enumerate(AXES):
        axis_extent[a] = {"-": float(ext_neg[i] * lim_user[i]), "+": float(ext_pos[i] * lim_user[i])}
    dt = rng.normal(size=(n_dirs, 3))
    dt /= np.linalg.norm(dt, axis=1, keepdims=True)
    # the axes are among the directions: their extents are axis_extent's
    t_axes = min(min(axis_extent[a]["-"], axis_extent[a]["+"]) for a in AXES[:3])
    r_axes = min(min(axis_extent[a]["-"], axis_extent[a]["+"]) for a in AXES[3:])
    Dt = np.hstack([dt * t_range_mm * MM, np.zeros((len(dt), 3))])
    rho_t = min(t_axes, float(_ray_exit(model, Dt, 1.0, c_star, margin).min() * t_range_mm))
    Dr = np.hstack([np.zeros((len(dt), 3)), dt * r_range_deg * DEG])
    rho_r = min(r_axes, float(_ray_exit(model, Dr, 1.0, c_star, margin).min() * r_range_deg))
    d6 = rng.normal(size=(n_dirs, 6))
    d6 /= np.linalg.norm(d6, axis=1, keepdims=True)
    d6 = np.vstack([np.eye(6), -np.eye(6), d6])
    scale6 = np.array([max(rho_t, 1e-9) * MM] * 3 + [max(rho_r, 1e-9) * DEG] * 3)
    smax6 = float(np.min(lim / scale6))
    alpha = float(_ray_exit(model, d6 * scale6, smax6, c_star, margin).min())
    return axis_extent, rho_t, rho_r, alpha


def _region_extent(model: PoseModel, margin: float, lim_user: np.ndarray) -> dict:
    """How far along each axis (both signs) from the goal the condition holds, and the targets stay in view.

    Rays from the goal, not the level set: ``condition`` is where the region's test first fails (or ``ê``
    is undefined), ignoring the image; ``view`` where a point first leaves the image or comes closer than
    :data:`Z_MIN` [mm, deg; the search range when neither happens].
    """
    def cond_fails(ev):
        return ~holds(ev["lam"], margin) | ~np.isfinite(ev["e_hat"]).all(axis=1)

    def view_fails(ev):
        return ~ev["in_view"]

    out = {}
    for key, f in (("condition", cond_fails), ("view", view_fails)):
        pos = _ray_exit(model, np.eye(6) * _to_si(lim_user)[None, :], 1.0, np.inf, margin, fails=f)
        neg = _ray_exit(model, -np.eye(6) * _to_si(lim_user)[None, :], 1.0, np.inf, margin, fails=f)
        out[key] = {a: {"-": float(neg[i] * lim_user[i]), "+": float(pos[i] * lim_user[i])} for i, a in enumerate(AXES)}
    return out


def convergence_domain(
    system: System,
    output: str,
    theta: np.ndarray | None = None,
    *,
    margin: float = DEFAULT_MARGIN,
    condition: str = "sym",
    t_range_mm: float = DEFAULT_T_RANGE_MM,
    r_range_deg: float = DEFAULT_R_RANGE_DEG,
    n_grid: int = 61,
    slices=DEFAULT_SLICES,
    n_dirs: int = 200,
    n_starts: int = 6,
    seed: int = 0,
) -> Domain:
    """Estimate the convergence domain of a camera (or camera combination) at calibration error θ.

    Parameters
    ----------
    system : System
    output : str
        A camera or a combination of cameras.
    theta : (dim,) array, optional
        Calibration error (file units); default θ = 0.
    margin : float
        The region is ``λ_min(sym M(pose)) ≥ margin`` (the positivity rule).
    condition : {"sym", "decrease"}
        ``sym``: the region is ``λ_min(sym M) ≥ margin`` (``V`` decreases whatever ``ê``; the default).
        ``decrease``: ``êᵀ M ê ≥ margin ‖ê‖²``, the exact condition for ``V = ‖ê‖²`` to decrease at the
        pose, which is all the level-set argument needs (a weaker test, the same argument).
    t_range_mm, r_range_deg : float
        Half-ranges of the search (translations, rotations).
    n_grid : int
        Points per axis of each 2-D slice.
    slices : sequence of (axis, axis)
        From ``tx ty tz`` [mm], ``rx ry rz`` [deg].
    n_dirs : int
        Sampled directions for the overall radii.
    n_starts : int
        IPOPT starts for ``c*`` and for the local minima.
    seed : int

    Returns
    -------
    Domain

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> d = convergence_domain(load_system(), "left", n_grid=11, n_dirs=20, n_starts=2)
    >>> d.translation_radius_mm > 10.0
    True
    """
    margin = check_margin(margin)
    t0 = time.perf_counter()
    th = system.box.nominal() if theta is None else np.asarray(theta, float)
    model = PoseModel(system, output, th, condition)
    lim_user = np.array([t_range_mm] * 3 + [r_range_deg] * 3, float)
    lim = _to_si(lim_user)
    rng = np.random.default_rng(seed)
    for sl in slices:
        for a in sl:
            if a not in AXES:
                raise InputError(f"domain: unknown axis {a!r}; axes: {', '.join(AXES)}")
    grids, R6, ev6, samples = _sample_poses(model, slices, lim_user, n_grid, rng)
    c_star, fpose, src = _c_star(model, samples, margin, lim, lim_user, n_starts, rng)
    out_slices = [_slice_domain(model_slice, c_star, margin, n_grid) for model_slice in grids]
    axis_extent, rho_t, rho_r, alpha = _extents(model, c_star, margin, lim, lim_user, t_range_mm, r_range_deg, n_dirs, rng)
    region_extent = _region_extent(model, margin, lim_user)
    # -- local minima -----------------------------------------------------
    seeds = _to_si(R6[np.argsort(ev6["norm_e"] / (np.linalg.norm(R6 / lim_user, axis=1) + 1e-12))[:n_starts]])
    seeds = np.vstack([seeds, _to_si(rng.uniform(-0.5, 0.5, (n_starts, 6)) * lim_user)])
    minima = _local_minima(model, seeds, lim, margin, c_star)
    nz = {system.box.keys[i]: float(v) for i, v in enumerate(th) if v != 0.0}
    return Domain(
        output=output,
        theta=nz,
        margin=float(margin),
        c_star=float(c_star),
        c_star_source=src,
        failing_pose={a: float(v) for a, v in zip(AXES, fpose)},
        axis_extent=axis_extent,
        translation_radius_mm=rho_t,
        rotation_radius_deg=rho_r,
        combined_factor=alpha,
        local_minima=minima,
        t_range_mm=float(t_range_mm),
        r_range_deg=float(r_range_deg),
        slices=tuple(out_slices),
        time_s=time.perf_counter() - t0,
        condition=condition,
        region_extent=region_extent,
    )
