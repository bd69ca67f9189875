"""Robustness radius: how much calibration error a design tolerates.

* **Box radius** ``s*``: the largest scaling of the error box about θ = 0
  (:meth:`ErrorBox.scaled`) for which the condition still holds, found by
  bisection on ``s`` with the worst-case NLP (:mod:`.worstcase`) as the inner
  test. The failing side is always backed by a re-verified counterexample
  ``θ`` (the breaking error, reported in physical units); the holding side is
  *found*, not proven (see :mod:`.certify` for proofs).
* **Per-parameter radius**: each parameter alone (the others at 0), in each
  direction, the smallest error that breaks the condition: a dense scan of
  ``t ↦ λ_min(sym M(t e_j))`` (numpy eigenvalues) followed by Brent's
  method on the first sign change; reported as sentences such as
  "a hand-eye yaw error of +7.3° breaks camera 'left'" or "depth
  underestimated by more than 63 % breaks camera 'left'".

Relative parameters (``*_scale``: true = estimate·(1+δ) or ẑ = z·(1+δ)) are
limited to ``δ > −1`` (:data:`PHYSICAL_SCALE_MIN`): beyond it a focal length,
depth or stiffness would be negative.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from toolkit.paper.calibration import PHYSICAL_SCALE_MIN
from toolkit.paper.positivity import DEFAULT_MARGIN, check_margin, holds
from toolkit.paper.system import System

from .worstcase import WorstCaseProblem, condition_value, worst_case

#: the searches stop at this multiple of the box
DEFAULT_MAX_SCALE = 20.0
#: relative precision of the box-radius bisection
SCALE_RTOL = 1e-3
#: points of the per-parameter scan in each direction
SCAN_POINTS = 2001
#: absolute precision of Brent's method, as a fraction of the parameter's span
BRENT_XTOL = 1e-9


def _noun(key: str, v: float, unit: str) -> str:
    """Physical description of a single error ``key = v`` (file units)."""
    name = key.split(".", 1)[1]
    pct = abs(v) * 100.0
    more, less = ("above", "below")
    if name in ("fx_scale", "fy_scale"):
        return f"a true focal length {name[:2]} {pct:.3g} % {more if v > 0 else less} its estimate"
    if name == "depth_scale":
        return f"depth {'overestimated' if v > 0 else 'underestimated'} by more than {pct:.3g} %"
    if name == "stiffness_scale":
        return f"a contact stiffness {pct:.3g} % {more if v > 0 else less} nominal"
    if name in ("u0_px", "v0_px"):
        return f"a principal-point {name[:2]} offset of {v:+.3g} px"
    if name.startswith("handeye_"):
        axis = name.split("_")[1]
        if unit == "deg":
            return f"a hand-eye {axis} error of {v:+.3g}°"
        return f"a hand-eye {axis} error of {v:+.3g} {unit}"
    if name.startswith("normal_tilt_"):
        return f"a contact-normal tilt about {name.split('_')[2]} of {v:+.3g}°"
    return f"{name} = {v:+.4g} {unit}"


def _what(system: System, output: str) -> str:
    subs = system.subsystems
    if output in subs:
        return "camera" if subs[output].kind == "camera" else "force sensor"
    return "combination"


def describe_break(system: System, output: str, key: str, value: float) -> str:
    """Sentence for a breaking error, e.g. "a hand-eye yaw error of +7.3° breaks camera 'left'"."""
    unit = system.box.params[system.box.index(key)].unit
    sensor = key.split(".", 1)[0]
    of = "" if sensor == output else f" of {_what(system, sensor)} '{sensor}'"
    return f"{_noun(key, value, unit)}{of} breaks {_what(system, output)} '{output}'"


def physical_limits(system: System) -> tuple[np.ndarray, np.ndarray]:
    """Bounds beyond which errors are unphysical (``*_scale ≥ −0.999``; others unbounded)."""
    lo = np.array([PHYSICAL_SCALE_MIN if p.name.endswith("_scale") else -np.inf for p in system.box.params])
    return lo, np.full(system.box.dim, np.inf)


@dataclass(frozen=True)
class ParamRadius:
    """The smallest error of one parameter alone that breaks the condition, in one direction.

    Attributes
    ----------
    key, unit : str
    direction : {"+", "-"}
    break_value : float or None
        In file units; ``None`` if the condition held up to ``searched_to``.
    searched_to : float
        Farthest value examined (file units).
    box_multiple : float or None
        ``|break_value|`` over the box bound on that side (``None`` if that bound is 0).
    text : str
    """

    key: str
    unit: str
    direction: str
    break_value: float | None
    searched_to: float
    box_multiple: float | None
    text: str

    def as_dict(self) -> dict:
        return {
            "key": self.key,
            "unit": self.unit,
            "direction": self.direction,
            "break_value": self.break_value,
            "searched_to": self.searched_to,
            "box_multiple": self.box_multiple,
            "text": self.text,
        }


@dataclass(frozen=True)
class Radius:
    """Robustness radius of one output.

    Attributes
    ----------
    output, condition : str
    margin : float
        The condition holds where ``value ≥ margin`` (the positivity rule, :func:`toolkit.paper.positivity.holds`).
    status : {"breaks", "holds_to_limit", "fails_at_nominal"}
    scale : float
        Largest box scaling found to hold (``s*``; 0 if it fails at θ = 0).
    scale_break : float or None
        Smallest scaling at which a verified counterexample was found.
    breaking_theta : dict key → {value, unit}
        That counterexample (non-zero components, file units).
    breaking_value : float or None
        The condition at the counterexample (numpy).
    per_parameter : tuple of ParamRadius
    n_nlp : int
        Worst-case NLP solves used by the bisection.
    time_s : float
    """

    output: str
    condition: str
    margin: float
    status: str
    scale: float
    scale_break: float | None
    breaking_theta: dict
    breaking_value: float | None
    per_parameter: tuple
    n_nlp: int
    time_s: float
    box_at_radius: dict

    def weakest(self, n: int = 3) -> list[ParamRadius]:
        """The ``n`` parameters that break at the smallest multiple of their box bound."""
        br = [p for p in self.per_parameter if p.break_value is not None and p.box_multiple is not None]
        return sorted(br, key=lambda p: p.box_multiple)[:n]

    def as_dict(self) -> dict:
        return {
            "output": self.output,
            "condition": self.condition,
            "margin": self.margin,
            "status": self.status,
            "scale": self.scale,
            "scale_break": self.scale_break,
            "label": "bisection on the box scale with the worst-case NLP as inner test: "
            "the break is a verified counterexample, the holding side is found, not proven",
            "breaking_theta": self.breaking_theta,
            "breaking_value": self.breaking_value,
            "box_at_radius": self.box_at_radius,
            "per_parameter": [p.as_dict() for p in self.per_parameter],
            "weakest": [p.as_dict() for p in self.weakest(10)],
            "n_nlp": self.n_nlp,
            "time_s": self.time_s,
        }


def _scale_limit(system: System, P: WorstCaseProblem, max_scale: float) -> float:
    """Largest box scaling that stays physical (relative parameters above −1)."""
    plo, _ = physical_limits(system)
    s = max_scale
    for j in P.index:
        for b in (system.box.lo[j], system.box.hi[j]):
            if b < 0 and np.isfinite(plo[j]):
                s = min(s, plo[j] / b)
    return float(s)


def parameter_radius(
    system: System,
    output: str,
    key: str,
    *,
    condition: str = "sym",
    margin: float = DEFAULT_MARGIN,
    max_scale: float = DEFAULT_MAX_SCALE,
    problem: WorstCaseProblem | None = None,
) -> tuple[ParamRadius, ParamRadius]:
    """Smallest breaking error of parameter ``key`` alone, in the − and + directions."""
    P = problem if problem is not None else WorstCaseProblem(system, output)
    j = system.box.index(key)
    p = system.box.params[j]
    plo, phi = physical_limits(system)
    a = list(P.index).index(j)
    span = P.span[a]

    def value(t: float) -> float:
        u = np.zeros(P.n)
        u[a] = t / span
        return float(condition_value(P.evaluate_u(u[None])[0], condition)) - margin

    out = []
    for sign, bound in ((-1.0, p.lo), (1.0, p.hi)):
        reach = max_scale * (abs(bound) if bound != 0 else span)
        limit = plo[j] if sign < 0 else phi[j]
        tmax = min(reach, abs(limit)) if np.isfinite(limit) else reach
        ts = sign * np.linspace(0.0, tmax, SCAN_POINTS)
        U = np.zeros((SCAN_POINTS, P.n))
        U[:, a] = ts / span
        v = condition_value(P.evaluate_u(U), condition) - margin
        bad = np.flatnonzero(~(v > 0))  # nan counts as failing
        if bad.size == 0:
            brk = None
        elif bad[0] == 0:
            brk = 0.0
        else:
            k = bad[0]
            if np.isfinite(v[k]):
                brk = brentq(value, ts[k - 1], ts[k], xtol=BRENT_XTOL * span)
            else:
                brk = float(ts[k])
        out.append(param_radius_result(system, output, key, sign, bound, brk, float(ts[-1]), limit, tmax))
    return out[0], out[1]


def param_radius_result(system: System, output: str, key: str, sign: float, bound: float, brk: float | None,
                        searched_to: float, limit: float, tmax: float) -> ParamRadius:
    """The :class:`ParamRadius` of one side of a parameter's search: the break (or None), its multiple of the
    box bound and its sentence (or "still holds", with "(physical limit)" when the search stopped there)."""
    p = system.box.params[system.box.index(key)]
    mult = abs(brk) / abs(bound) if (brk is not None and bound != 0) else None
    if brk is None:
        lim = " (physical limit)" if np.isfinite(limit) and tmax == abs(limit) else ""
        txt = f"'{output}' still holds with {_noun(key, searched_to, p.unit).replace('by more than', 'by')}{lim}"
    else:
        txt = describe_break(system, output, key, float(brk))
    return ParamRadius(key, p.unit, "-" if sign < 0 else "+", None if brk is None else float(brk), searched_to, mult, txt)


def robustness_radius(
    system: System,
    output: str,
    *,
    condition: str = "sym",
    margin: float = DEFAULT_MARGIN,
    max_scale: float = DEFAULT_MAX_SCALE,
    rtol: float = SCALE_RTOL,
    per_parameter: bool = True,
    n_samples: int = 1024,
    n_starts: int = 3,
    seed: int = 0,
    problem: WorstCaseProblem | None = None,
) -> Radius:
    """Largest scaling of the box (and of each parameter alone) for which the condition holds.

    Parameters
    ----------
    system : System
    output : str
    condition : {"sym", "eig"}
    margin : float
        The condition holds where ``value ≥ margin`` (units of ``M``; :func:`toolkit.paper.positivity.holds`).
    max_scale : float
        Search up to this multiple of the box (or the physical limit of
        relative parameters, whichever is smaller).
    rtol : float
        Relative precision of the bisection on the scale.
    per_parameter : bool
        Also compute the per-parameter radii.
    n_samples, n_starts, seed
        Passed to :func:`worst_case` (inner test).
    problem : WorstCaseProblem, optional
        Reuse a built problem of ``output`` (its CasADi map and IPOPT solvers).

    Returns
    -------
    Radius

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> r = robustness_radius(load_system(), "left", per_parameter=False)
    >>> r.status, round(r.scale_break, 2)       # the box can grow ×2.23 before eq. 17 fails
    ('breaks', 2.23)
    """
    margin = check_margin(margin)
    t0 = time.perf_counter()
    P = problem if problem is not None else WorstCaseProblem(system, output)
    box = system.box
    smax = _scale_limit(system, P, max_scale)
    nlp = 0

    def test(s: float):
        nonlocal nlp
        nlp += 1
        return worst_case(system, output, condition, scale=s, n_samples=n_samples, n_starts=n_starts, seed=seed, problem=P)

    w0 = test(0.0)
    lo_s, hi_s, hi_wc = 0.0, None, None
    if not holds(w0.value, margin):
        status, hi_s, hi_wc = "fails_at_nominal", 0.0, w0
    else:
        s = 1.0 if smax >= 1.0 else smax
        while True:
            w = test(s)
            if holds(w.value, margin):
                lo_s = s
                if s >= smax:
                    break
                s = min(2.0 * s, smax)
            else:
                hi_s, hi_wc = s, w
                break
        if hi_s is None:
            status = "holds_to_limit"
        else:
            status = "breaks"
            while hi_s - lo_s > rtol * hi_s:
                mid = 0.5 * (lo_s + hi_s)
                w = test(mid)
                if holds(w.value, margin):
                    lo_s = mid
                else:
                    hi_s, hi_wc = mid, w
    breaking = {}
    if hi_wc is not None:
        breaking = {k: {"value": d["value"], "unit": d["unit"]} for k, d in hi_wc.worst_errors().items()}
    rel = [box.keys[j] for j in P.index]
    at_r = {k: {"lo": box.params[box.index(k)].lo * lo_s, "hi": box.params[box.index(k)].hi * lo_s, "unit": box.params[box.index(k)].unit} for k in rel}
    per = []
    if per_parameter and status != "fails_at_nominal":
        for k in rel:
            per.extend(parameter_radius(system, output, k, condition=condition, margin=margin, max_scale=max_scale, problem=P))
    return Radius(
        output=output,
        condition=condition,
        margin=float(margin),
        status=status,
        scale=float(lo_s),
        scale_break=None if hi_s is None else float(hi_s),
        breaking_theta=breaking,
        breaking_value=None if hi_wc is None else float(hi_wc.value),
        per_parameter=tuple(per),
        n_nlp=nlp,
        time_s=time.perf_counter() - t0,
        box_at_radius=at_r,
    )
