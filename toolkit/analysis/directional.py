"""The directional test of a loop whose task is not differentiable at its goal (2.5-D cameras, eq. 18).

With an error in the intrinsics, the homography a 2.5-D camera measures,
``Â⁻¹A H A⁻¹Â``, is not of the form ``R + t nᵀ`` with one normal for every
motion: the decomposed normal, and with it ``log ρ`` and ``θu``, depends on
the direction in which the camera leaves its goal. The estimated task is then
homogeneous of degree one near the goal, ``ê(hξ) ≈ h g(ξ)`` for ``h → 0⁺``,
but ``g`` is not linear: no Jacobian ``M`` exists there. With exact
intrinsics (hand-eye and depth errors only) it does, ``g(ξ) = M ξ``.

For the closed loop ``ẋ = −λ ê(x)`` the function ``V = ½‖x‖²`` decreases
near the goal when

    μ = min over unit ξ of  ξᵀ g(ξ)  >  0,

a sufficient condition (``V̇ ≈ −λ ‖x‖² ξᵀ g(ξ)``; for a linear ``g`` it is
``λ_min(sym M) > 0``, the test of eq. 13-17). This module evaluates
``g`` by one-sided differences of the controller's own task
(:meth:`toolkit.paper.CameraSubsystem.task_function_25d`, the pipeline the
simulation runs) and minimises ``ξᵀ g(ξ)`` over a set of unit directions,
refined locally. A combination sums ``κ_i g_i`` (force sensors and 2-D
cameras contribute ``M_i ξ``). Numeric only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.stats import norm, qmc

from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous, inv_transform
from toolkit.paper.calibration import check_seed
from toolkit.paper.positivity import DEFAULT_MARGIN, check_margin
from toolkit.paper.system import System

from .robust.radius import DEFAULT_MAX_SCALE, ParamRadius, param_radius_result, physical_limits

#: one-sided step of the directional derivative [m, rad]: the pipeline rounds at ≈ 3e-10 near the goal
#: (tests/paper/test_law_25d.py), so g is good to ≈ 3e-5 relative; the next-order term is O(h)
STEP = 1e-5
#: unit directions tried before the local refinement
DEFAULT_DIRECTIONS = 64


def unit_directions(n: int = DEFAULT_DIRECTIONS, seed: int = 0) -> np.ndarray:
    """``n`` unit twists ``[v; ω]`` spread over the 5-sphere (scrambled Sobol through the normal's inverse
    CDF), after the 12 axes ``±e_k`` [-]."""
    m = int(np.ceil(np.log2(max(n, 1))))
    z = norm.ppf(np.clip(qmc.Sobol(6, scramble=True, seed=check_seed(seed)).random_base2(m)[: max(n, 1)], 1e-12, 1 - 1e-12))
    axes = np.vstack([np.eye(6), -np.eye(6)])
    d = np.vstack([axes, z / np.linalg.norm(z, axis=1, keepdims=True)])
    return d[: 12 + n]


def _sensor_g(system: System, name: str, err: Mapping[str, Any], h: float, eTe: np.ndarray | None = None):
    """``ξ ↦ g_i(ξ)`` of one sensor at its calibration error: flange twist ξ in the current flange frame, at
    the flange displacement ``eTe`` from its desired pose (``e*Te``, 4×4; default the goal)."""
    s = system.subsystems[name]
    if s.kind == "camera" and s.is_25d:
        eTc = np.asarray(s.true_eTc(err), float)
        cTe = inv_transform(eTc)
        law, read = s.law_25d(err)
        Pstar = s.desired_points_camera()
        base = np.eye(4) if eTe is None else np.asarray(eTe, float)

        def task(X: np.ndarray) -> np.ndarray:
            T = inv_transform(cTe @ X @ eTc)       # the desired camera frame in the current one
            return law.task(read((T[:3, :3] @ Pstar.T).T + T[:3, 3]))

        e0 = task(base)

        def g(xi: np.ndarray) -> np.ndarray:
            # the flange moved by h·ξ (a first-order retraction of exp: the same derivative at h → 0⁺)
            return (task(base @ np.asarray(homogeneous(angvec2r(h * xi[3:]), h * xi[:3]), float)) - e0) / h

        return g
    if s.kind == "camera" and eTe is not None:
        M = np.asarray(system.subsystem_M(name, err, cTcstar=s.desired_in_current(err, eTe)), float)
    else:
        M = np.asarray(system.subsystem_M(name, err), float)
    return lambda xi: M @ xi


def directional_function(system: System, output: str, theta: np.ndarray, h: float = STEP,
                         eTe: np.ndarray | None = None):
    """``ξ ↦ g(ξ)`` of an output (a sensor or a combination ``Σ κ_i g_i``) at the calibration error ``theta``,
    at the goal or at the flange displacement ``eTe`` (``e*Te``, 4×4; cameras only away from the goal)."""
    errs = system.split(np.asarray(theta, float))
    if output in system.subsystems:
        return _sensor_g(system, output, errs[output], h, eTe)
    if output not in system.combinations:
        raise InputError(f"unknown output {output!r} (expected one of: {', '.join(system.output_names)})")
    parts = [(float(k), _sensor_g(system, n, errs[n], h, eTe)) for n, k in system.combinations[output].items() if k > 0]
    return lambda xi: sum(k * g(xi) for k, g in parts)


def directional_margin(system: System, output: str, theta: np.ndarray, directions: np.ndarray | None = None,
                       refine: bool = True, h: float = STEP, eTe: np.ndarray | None = None) -> dict:
    """``μ = min over unit ξ of ξᵀ g(ξ)`` of an output at ``theta`` and the direction that attains it.

    The minimum over ``directions`` (default :func:`unit_directions`), then a local refinement
    (Nelder-Mead on the normalised twist) from the best one. At the goal, or at the flange displacement
    ``eTe`` (``e*Te``, 4×4): there ``μ`` is the test of ``V = ½‖x‖²`` for a task that is not differentiable
    at that pose, and ``λ_min(sym M)`` where it is. Returns ``margin``, ``direction`` (6,) and ``evaluations``.
    """
    g = directional_function(system, output, theta, h, eTe)
    D = unit_directions() if directions is None else np.asarray(directions, float)
    vals = np.array([xi @ g(xi) for xi in D])
    k = int(np.argmin(vals))
    best, xi_best, n_eval = float(vals[k]), D[k], len(D)
    if refine:
        def f(y: np.ndarray) -> float:
            u = y / np.linalg.norm(y)
            return float(u @ g(u))

        r = minimize(f, xi_best, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-7, "maxfev": 400})
        n_eval += int(r.nfev)
        if r.fun < best:
            best, xi_best = float(r.fun), r.x / np.linalg.norm(r.x)
    return {"margin": best, "direction": np.asarray(xi_best, float), "evaluations": n_eval}


def directional_margins(system: System, theta: np.ndarray, directions: np.ndarray | None = None,
                        h: float = STEP) -> dict[str, float]:
    """The directional margin of every output of ``system`` at ``theta`` over ``directions`` (no refinement).

    Each sensor's ``g`` is evaluated once per direction and the combinations sum them, so a point costs
    one pipeline evaluation per direction and 2.5-D camera (≈ 0.1 s for the 2.5-D example's two cameras
    and 76 directions). Returns ``{output: μ}`` in ``system.output_names`` order: the quantity of
    ``taskfn report`` and ``taskfn sweep`` on a system with 2.5-D cameras.
    """
    D = unit_directions() if directions is None else np.asarray(directions, float)
    errs = system.split(np.asarray(theta, float))
    G = {n: np.array([g(xi) for xi in D]) for n in system.subsystems
         for g in (_sensor_g(system, n, errs[n], h),)}                                # directions × 6
    out = {n: float(np.min(np.einsum("ij,ij->i", D, G[n]))) for n in system.subsystems}
    for c, w in system.combinations.items():
        Gc = sum(float(k) * G[n] for n, k in w.items() if k > 0)
        out[c] = float(np.min(np.einsum("ij,ij->i", D, Gc)))
    return {o: out[o] for o in system.output_names}


def directional_evaluator(system: System):
    """The sweep evaluator of a system with 2.5-D cameras: ``evaluator(thetas) → {"directional": (N, K)}``,
    :func:`directional_margins` over :func:`unit_directions` at each point (numpy, one core; the
    ``directional`` backend of :mod:`toolkit.native.evaluate`'s table)."""
    from toolkit.native.evaluate import QUANTITIES_25D, Evaluator

    D = unit_directions()
    names = list(system.output_names)

    def fn(th):
        out = np.empty((th.shape[0], len(names)))
        for i, x in enumerate(th):
            m = directional_margins(system, x, D)
            out[i] = [m[n] for n in names]
        return {"directional": out}

    return Evaluator("directional", names, QUANTITIES_25D, fn,
                     f"directional test over {len(D)} unit twists, the controller's homography pipeline (numpy), "
                     "one core per worker")


#: points of the per-parameter scan on each side, and bisection steps on the first failing interval
RADIUS_SCAN = 12
RADIUS_BISECT = 12


def directional_parameter_radius(system: System, output: str, key: str, *, margin: float = DEFAULT_MARGIN,
                                 max_scale: float = DEFAULT_MAX_SCALE,
                                 directions: np.ndarray | None = None) -> tuple[ParamRadius, ParamRadius]:
    """The smallest error of parameter ``key`` alone that breaks the directional test, in the − and + directions.

    A scan of ``RADIUS_SCAN`` points up to ``max_scale`` × the box bound (or the physical limit of a
    ``*_scale`` parameter), then a bisection on the first failing interval. ``μ`` over a finite set of
    directions is an upper bound of the true minimum, so a break is backed by a direction with
    ``ξᵀ g(ξ) < margin`` (a verified counterexample); a hold is found, not proven. Same
    :class:`~toolkit.analysis.robust.radius.ParamRadius` as the smooth radius.
    """
    D = unit_directions() if directions is None else np.asarray(directions, float)
    j = system.box.index(key)
    p = system.box.params[j]
    plo, phi = physical_limits(system)
    span = float(p.hi - p.lo) or 1.0

    def mu(t: float) -> float:
        th = system.box.nominal()
        th[j] = t
        return directional_margin(system, output, th, D, refine=False)["margin"] - margin

    out = []
    for sign, bound in ((-1.0, p.lo), (1.0, p.hi)):
        reach = max_scale * (abs(bound) if bound != 0 else span)
        limit = plo[j] if sign < 0 else phi[j]
        tmax = min(reach, abs(limit)) if np.isfinite(limit) else reach
        ts = sign * np.linspace(0.0, tmax, RADIUS_SCAN + 1)[1:]
        brk, prev = None, 0.0
        for t in ts:
            if not mu(float(t)) >= 0:
                a, b = prev, float(t)
                for _ in range(RADIUS_BISECT):
                    m = 0.5 * (a + b)
                    a, b = (m, b) if mu(m) >= 0 else (a, m)
                brk = b
                break
            prev = float(t)
        out.append(param_radius_result(system, output, key, sign, bound, brk, float(ts[-1]), limit, tmax))
    return out[0], out[1]


def directional_radius(system: System, output: str, *, margin: float = DEFAULT_MARGIN,
                       max_scale: float = DEFAULT_MAX_SCALE) -> dict:
    """Per-parameter break points of an output under the directional test (2.5-D systems), as a JSON-able dict.

    ``status``: ``fails_at_nominal``, ``breaks`` (a parameter alone breaks it within the search) or
    ``holds_to_limit``; ``weakest``: the breaks sorted by their multiple of the box bound. The box scale
    ``s*`` of the smooth radius is not computed (``scale`` None): it needs the worst case over the whole
    scaled box, an NLP on a smooth ``M``.
    """
    import time

    margin = check_margin(margin)
    t0 = time.perf_counter()
    nominal = directional_margin(system, output, system.box.nominal())["margin"]
    sensors = set(system.combinations.get(output, {output: 1.0}))
    per = [] if not nominal >= margin else [
        r for p in system.box.params if p.sensor in sensors
        for r in directional_parameter_radius(system, output, p.key, margin=margin, max_scale=max_scale)]
    br = sorted((r for r in per if r.break_value is not None and r.box_multiple is not None),
                key=lambda r: r.box_multiple)
    status = "fails_at_nominal" if not nominal >= margin else ("breaks" if br else "holds_to_limit")
    return {"output": output, "condition": "directional", "margin": margin, "status": status, "scale": None,
            "scale_break": None, "nominal_margin": nominal,
            "label": "each parameter alone: scan and bisection of the directional test; a break is a verified "
                     "direction, a hold is found, not proven",
            "per_parameter": [r.as_dict() for r in per], "weakest": [r.as_dict() for r in br[:10]],
            "time_s": time.perf_counter() - t0}


def directional_worst_case(system: System, output: str, n_samples: int = 64, seed: int = 0, scale: float = 1.0,
                           sweeps: int = 2) -> dict:
    """The calibration error of the box with the smallest directional margin of an output (found, not proven).

    ``n_samples`` scrambled-Sobol samples of the box scaled by ``scale`` (the 2.5-D report's look), then
    ``sweeps`` passes of a coordinate search from the worst one: each parameter in turn moved to either
    bound of the box, or left, whichever gives the smallest ``μ`` (worst cases sit at vertices of the box
    in the runs of docs/robustness.md); last, the worst point's direction refined
    (:func:`directional_margin`). Returns ``theta`` (file units), ``margin``, ``direction``,
    ``sampled_margin`` (the best sample's) and ``evaluations``. The worst case of a smooth ``M``
    (:func:`toolkit.analysis.robust.worst_case`) is an NLP over the box; the directional margin is not
    smooth in θ, so it is sampled and searched.
    """
    D = unit_directions(seed=seed)
    box = system.box
    sensors = set(system.combinations.get(output, {output: 1.0}))
    thetas = box.sample(int(n_samples), method="sobol", seed=seed) * float(scale)

    def mu(th: np.ndarray) -> float:
        return directional_margin(system, output, th, D, refine=False)["margin"]

    vals = [mu(th) for th in thetas]
    i = int(np.argmin(vals))
    best, th = float(vals[i]), np.array(thetas[i], float)
    n_eval = len(vals)
    for _ in range(int(sweeps)):
        moved = False
        for j, p in enumerate(box.params):
            if p.sensor not in sensors:
                continue
            for v in (p.lo * scale, p.hi * scale):
                if v == th[j]:
                    continue
                trial = th.copy()
                trial[j] = v
                m = mu(trial)
                n_eval += 1
                if m < best:
                    best, th, moved = m, trial, True
        if not moved:
            break
    r = directional_margin(system, output, th, D)
    return {"theta": th, "margin": float(min(best, r["margin"])), "direction": r["direction"],
            "sampled_margin": float(vals[i]), "evaluations": n_eval + r["evaluations"]}
