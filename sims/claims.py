"""Verdicts of a simulation on the claims of a design: CONFIRMED, REFUTED or UNDECIDED.

A scenario tests some claims of the design (the analysis' verdicts, the
bounds the design file states). :func:`judge` gives one verdict per claim,
with the numbers; :func:`overall` the scenario's verdict (``taskfn simulate``
exits 0 when it is CONFIRMED, 1 otherwise, 2 on bad input).

Episodes
--------
:func:`episode_outcome` classifies one episode for the kind of claim it
tests (``concerns``) as ``supports``, ``refutes`` or ``undecided``, with a
one-line reason:

* a success (``converged``, ``inserted``, ``engaged``) supports the claim;
* a failure whose reason is in :data:`REFUTING` ``[concerns]`` refutes it —
  ``stability``: ``diverged``, ``nan``, ``torque_limit``; ``convergence``
  (the servo reaches its goal, what the analysis' stable verdicts claim):
  those and ``local_minimum``, ``stalled``; ``insertion``: ``jam``,
  ``stalled``, ``local_minimum``, ``diverged``, ``nan``, ``torque_limit``;
* ``lost_target`` is undecided: the analysis assumes the targets visible
  (the episode left the analysis' assumptions); so is a failure that does not
  concern the claim (e.g. a ``jam`` for ``stability``);
* ``timeout`` (:func:`timeout_outcome`), in this order:

  - an insertion whose image converged but whose peg is not in: refutes
    ``insertion``, supports ``stability`` and ``convergence``;
  - the image-error rate is ``r = λ·Σκ_cameras`` (``λ`` the episode's gain,
    the slower end ``min(λ₀, λ∞)`` of an adaptive law; ``Σκ_cameras`` the
    weight of the cameras in the normalised combined law, so that
    ``e(t) ≈ e₀·exp(−r t)`` with ``M_i = I``; a caller that knows the
    closed-loop matrix passes ``r = λ·min Re eig(Σκ_i M_i)``), and the time
    to reach the threshold ``ε`` (1 px) from the initial error ``e₀`` is
    ``t_need = ln(e₀/ε)/r``. The last window of the image error (max over
    cameras, from the episode's trace) is
    ``W = max(TIMEOUT_WINDOW_FRACTION·span, 3 vision periods)`` (``span``
    the trace's duration); over it the error went from ``e_a`` to ``e_b``
    (means of 3 samples). Without a trace the window is the whole episode
    (``e_a`` the initial, ``e_b`` the final error);
  - ``exp(−r W) > DECREASE_FRACTION`` (the fall rate ``r`` implies over the
    window is too small to see): **undecided** (too short);
  - ``e_b < DECREASE_FRACTION·e_a`` (still decreasing) or, for an insertion,
    the peg still moving over the window by the jam watch's measure (at
    least ``sims.loop.JAM_DEPTH_PROGRESS`` deeper or
    ``JAM_LATERAL_PROGRESS`` sideways, from the trace's peg tip: in contact
    the force loop, not the image, makes the progress): **undecided** — "too
    short" when ``t_need > t_max``; "slower than the rate λ implies" when
    ``t_need ≤ t_max`` (that is for a convergence-time claim; progress does
    not refute stability, convergence or insertion);
  - otherwise (the error stopped decreasing): **refutes** the claims that a
    ``stalled`` episode refutes (undecided for ``stability``).

Claims
------
Per scenario (:data:`CLAIMS`, a registry: :func:`register` adds a claim
function, :func:`judge` also takes ``extra`` ones). A claim over a set of
episodes is REFUTED when one episode refutes it, CONFIRMED when all
support it, else UNDECIDED.

* ``cover``: "stable over the box" — the design's two-camera combination
  (the ``*/two`` variants) converges for calibration errors drawn in its box.
  One vs two cameras is information (the table), not a claim.
* ``insertion``: "stable" and "inserts" on the ``combined`` variant (the
  design's law); "force ≤ F_max": the largest 10 ms-averaged peak force
  (:data:`FORCE_KEY`, what the force loop sees; the 1 kHz peak is in the
  detail) of the ``combined`` episodes against
  ``design.assumptions["max_contact_force_N"]``; UNDECIDED "the design states
  no force bound" without it (system files).
* ``large-error``: "inserts from Fig. 9's envelope": CONFIRMED when at least
  :data:`LARGE_ERROR_SUCCESS` (4/5) of the episodes insert, REFUTED when that
  is out of reach even if every undecided episode inserted, else UNDECIDED;
  and the force bound. A design whose ``insertion_<c>`` verdict says that
  fewer than 4/5 of Fig. 9's starts insert does not claim it: its claim is
  then "does not insert from Fig. 9's envelope", CONFIRMED when fewer than
  4/5 insert even if every undecided episode did, REFUTED when 4/5 insert.
  From an envelope (``--envelope``), and for a system file (no verdicts: the
  paper's claim), the claim is the positive one.
* ``refute``: "analysis verdicts agree with the simulation": per episode the
  analysis' ``stable_eig`` verdict (:func:`sims.scenarios.analysis_verdict`)
  against the episode's outcome for ``convergence`` (stable ↔ supports,
  unstable ↔ refutes), with ``r = λ·min Re eig(Σκ M)``; undecided episodes are
  excluded from the agreement and counted; CONFIRMED when every decided
  episode agrees and at least one is decided, REFUTED when one disagrees.
* ``insertion`` and ``large-error`` also: "insertion region" — for each
  combined episode the contact-phase analysis
  (:func:`predict_episode`: the approach of the image-based loop at the
  episode's drawn calibration and normal tilt, the contact gains at the
  nominal calibration and μ) predicts whether
  its start inserts; an episode agreeing supports it, a decided one
  disagreeing refutes it; CONFIRMED when every episode is decided and agrees.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.errors import InputError

SUPPORTS, REFUTES, UNDECIDED = "supports", "refutes", "undecided"
CONFIRMED, REFUTED = "CONFIRMED", "REFUTED"
#: the verdict of a claim when the episodes do not decide it
UNDECIDED_VERDICT = "UNDECIDED"

#: failure reasons that refute each kind of claim
REFUTING = {
    "stability": frozenset({"diverged", "nan", "torque_limit"}),
    "convergence": frozenset({"diverged", "nan", "torque_limit", "local_minimum", "stalled"}),
    "insertion": frozenset({"jam", "stalled", "local_minimum", "diverged", "nan", "torque_limit"}),
}
#: failure reasons outside the analysis' assumptions (always undecided), with why
OUTSIDE_ASSUMPTIONS = {"lost_target": "target lost: outside the analysis' assumption (targets visible)",
                       "features_undefined": "a 2.5-D camera's features are undefined there (degenerate homography "
                                             "or depth ratio ≤ 0): outside the analysis' assumptions"}
#: timeout: the image error "decreases" when it falls below this fraction over the window [-]
DECREASE_FRACTION = 0.95
#: timeout: the window is this fraction of the episode (at least 3 vision samples) [-]
TIMEOUT_WINDOW_FRACTION = 0.25
#: large-error: the fraction of the episodes that must insert (the issue's 4/5) [-]
LARGE_ERROR_SUCCESS = 0.8
#: the force compared with the design's bound: the 10 ms-averaged peak [N]
FORCE_KEY = "peak_force_10ms_N"


# ---------------------------------------------------------------- episodes
def camera_rate(result: dict) -> float | None:
    """The image-error rate ``λ·Σκ_cameras`` [1/s] of an episode (None: no camera).

    ``λ`` is the episode's gain (the slower end of an adaptive law);
    ``Σκ_cameras`` the weight of the cameras (those with a pixel error) in the
    normalised combined law: ``e(t) ≈ e₀·exp(−λ Σκ t)`` with ``M_i = I``.
    """
    cams = list((result.get("final_pixel_error") or {}).keys())
    w = result.get("weights") or {}
    k = sum(float(w.get(n, 0.0)) for n in cams)
    a = result.get("adaptive_gain")
    lam = min(float(a["lambda_0"]), float(a["lambda_inf"])) if a else result.get("gain")
    if lam is None or k <= 0:
        return None
    return float(lam) * k


def _judging_trace(result: dict) -> dict:
    """The episode's traces, else its compact ``progress`` trace (:meth:`sims.loop.Episode.result`)."""
    return result.get("traces") or result.get("progress") or {}


def _image_error_window(result: dict) -> tuple[float, float, float] | None:
    """``(e_a, e_b, W)``: max-over-cameras pixel error at the start and end of the last window [px, px, s]."""
    tr = _judging_trace(result)
    keys = [k for k in tr if k.startswith("pixel_error_")]
    t_end = float(result.get("t_end") or 0.0)
    if keys and "vision_t" in tr:
        t = np.asarray(tr["vision_t"], float)
        E = np.vstack([np.asarray(tr[k], float) for k in keys])
        ok = np.isfinite(t) & np.any(np.isfinite(E), axis=0)
        if ok.sum() >= 6:
            t = t[ok]
            e = np.nanmax(E[:, ok], axis=0)
            period = float(np.median(np.diff(t)))
            W = max(TIMEOUT_WINDOW_FRACTION * (t[-1] - t[0]), 3 * period)
            i_a = min(int(np.searchsorted(t, t[-1] - W)), len(t) - 6)
            return float(e[i_a:i_a + 3].mean()), float(e[-3:].mean()), float(t[-1] - t[i_a])
    e0, fin = result.get("initial_pixel_error"), result.get("final_pixel_error") or {}
    vals = [v for v in fin.values() if v is not None and np.isfinite(v)]
    if e0 is None or not vals:
        return None
    return float(e0), float(max(vals)), t_end


def _peg_moving(result: dict, W: float) -> str | None:
    """How the peg moved over the last ``W`` s when it made progress by the jam watch's measure
    (:data:`sims.loop.JAM_DEPTH_PROGRESS` deeper or :data:`sims.loop.JAM_LATERAL_PROGRESS`
    sideways, from the trace ``tip``); ``""`` when it did not; None without a trace."""
    from .loop import JAM_DEPTH_PROGRESS, JAM_LATERAL_PROGRESS

    tr = _judging_trace(result)
    if "tip" not in tr or "t" not in tr:
        return None
    t, tip = np.asarray(tr["t"], float), np.asarray(tr["tip"], float)
    ok = np.isfinite(t) & np.all(np.isfinite(tip), axis=1)
    if ok.sum() < 2:
        return None
    t, tip = t[ok], tip[ok]
    a = tip[min(int(np.searchsorted(t, t[-1] - W)), len(t) - 2)]
    deeper, side = float(tip[-1, 2] - a[2]), float(np.linalg.norm(tip[-1, :2] - a[:2]))
    if deeper >= JAM_DEPTH_PROGRESS or side >= JAM_LATERAL_PROGRESS:
        return f"peg still moving ({deeper * 1e3:+.1f} mm deeper, {side * 1e3:.1f} mm sideways)"
    return ""


def timeout_outcome(result: dict, cfg: Any, concerns: str = "convergence",
                    rate: float | None = None) -> tuple[str, str]:
    """Outcome of a timed-out episode (the test of the module docstring).

    Parameters
    ----------
    result : dict
        The episode's result (:meth:`sims.loop.Episode.result`).
    cfg : EpisodeConfig
        Its configuration (``epsilon_px``, ``t_max``, ``task``).
    concerns : {"stability", "convergence", "insertion"}
    rate : float, optional
        Image-error rate [1/s]; default :func:`camera_rate`.

    Returns
    -------
    (outcome, reason)
    """
    t_max = float(getattr(cfg, "t_max", result.get("t_end") or 0.0))
    if getattr(cfg, "task", "position") == "insertion" and result.get("image_converged"):
        depth = result.get("final_depth_mm")
        where = f"peg at {depth:.1f} mm" if depth is not None else "peg not in"
        if concerns == "insertion":
            return REFUTES, f"timeout, image converged, peg not in: {where} at t_max {t_max:g} s"
        return SUPPORTS, f"timeout, image converged: {where} at t_max {t_max:g} s"
    r = camera_rate(result) if rate is None else rate
    win = _image_error_window(result)
    if win is None or r is None:
        return UNDECIDED, f"timeout, no image error: nothing to judge the rate by (t_max {t_max:g} s)"
    e_a, e_b, W = win
    eps = float(getattr(cfg, "epsilon_px", 1.0))
    e0 = float(result.get("initial_pixel_error") or e_a)
    t_need = np.log(max(e0, eps) / eps) / r if r > 0 else np.inf
    need = f"{t_need:.0f} s" if np.isfinite(t_need) else "∞"
    falls = f"{e_a:.1f} → {e_b:.1f} px in the last {W:.0f} s"
    if not r > 0 or np.exp(-r * W) > DECREASE_FRACTION:
        return UNDECIDED, (f"timeout, too short to see a fall: at rate {r:.3g}/s over {W:.1f} s "
                           f"({falls}); {eps:g} px needs {need}, t_max {t_max:g} s")
    moving = _peg_moving(result, W) if getattr(cfg, "task", "position") == "insertion" else None
    if e_b < DECREASE_FRACTION * e_a or moving:
        still = f"still decreasing ({falls})" if e_b < DECREASE_FRACTION * e_a else f"{moving} ({falls})"
        longer = "; a longer run may decide it" if getattr(cfg, "task", None) == "insertion" else ""
        if t_need > t_max:
            return UNDECIDED, (f"timeout, too short: at rate {r:.3g}/s {e0:.0f} → {eps:g} px needs {need} "
                               f"> t_max {t_max:g} s; {still}{longer}")
        return UNDECIDED, (f"timeout, progressing but slower than λ implies: {still}; at rate "
                           f"{r:.3g}/s {eps:g} px by {need} ≤ t_max {t_max:g} s{longer}")
    why = f"timeout, image error stopped decreasing: {falls}{'; peg not moving' if moving is not None else ''} " \
          f"(t_max {t_max:g} s)"
    if "stalled" in REFUTING[concerns]:
        return REFUTES, why
    return UNDECIDED, why + f", which does not test {concerns}"


def episode_outcome(result: dict, cfg: Any, concerns: str | None = None,
                    rate: float | None = None) -> tuple[str, str]:
    """Whether an episode supports, refutes or does not decide a claim (rules: module docstring).

    Parameters
    ----------
    result : dict
        The episode's result (:meth:`sims.loop.Episode.result`): ``status``,
        ``reason``, ``detail``, ``t_fail``, ``t_end``, pixel errors, gain, weights.
    cfg : EpisodeConfig
        Its configuration.
    concerns : {"stability", "convergence", "insertion"}, optional
        The kind of claim; default ``insertion`` for an insertion task, else
        ``convergence``.
    rate : float, optional
        Image-error rate for the timeout test [1/s] (default :func:`camera_rate`).

    Returns
    -------
    (outcome, reason) : (str, str)
        ``outcome`` one of ``supports``, ``refutes``, ``undecided``; ``reason`` one line.

    Raises
    ------
    InputError
        An unknown ``concerns``.

    Examples
    --------
    >>> episode_outcome({"status": "failure", "reason": "diverged", "t_fail": 1.5,
    ...                  "detail": "pose error 74 mm, 5°"}, None)
    ('refutes', 'diverged at 1.5 s: pose error 74 mm, 5°')
    """
    if concerns is None:
        concerns = "insertion" if getattr(cfg, "task", "position") == "insertion" else "convergence"
    if concerns not in REFUTING:
        raise InputError(f"unknown kind of claim {concerns!r} (expected one of: {', '.join(REFUTING)})")
    status, reason = result.get("status"), result.get("reason")
    if status == "success":
        return SUPPORTS, str(reason)
    if reason == "timeout":
        return timeout_outcome(result, cfg, concerns, rate)
    t = result.get("t_fail")
    at = f" at {t:.1f} s" if t is not None else ""
    detail = f": {result['detail']}" if result.get("detail") else ""
    if reason in OUTSIDE_ASSUMPTIONS:
        return UNDECIDED, f"{reason}{at}: {OUTSIDE_ASSUMPTIONS[reason]}"
    if reason in REFUTING[concerns]:
        return REFUTES, f"{reason}{at}{detail}"
    return UNDECIDED, f"{reason}{at}{detail} (does not test {concerns})"


# ---------------------------------------------------------------- claims
@dataclass(frozen=True)
class Context:
    """What a claim function reads: the scenario, the design, its episodes and summary.

    Attributes
    ----------
    scenario : str
    design : SimDesign
    jobs : list of (variant, EpisodeConfig, keep_traces)
    results : list of dict
        The episodes' results, in the order of ``jobs``.
    summary : dict
        :func:`sims.scenarios.summarize`'s summary.
    """

    scenario: str
    design: Any
    jobs: Sequence
    results: Sequence
    summary: dict

    def episodes(self, keep: Callable[[str], bool]) -> list[tuple[str, Any, dict]]:
        """``(variant, cfg, result)`` of the variants ``keep(variant)`` accepts."""
        return [(label, cfg, r) for (label, cfg, _), r in zip(self.jobs, self.results) if keep(label)]


#: a claim function: the claim dict, or None when the scenario does not test it
ClaimFn = Callable[[Context], "dict | None"]

#: the claims of each scenario (:func:`register` adds one)
CLAIMS: dict[str, list[ClaimFn]] = {"cover": [], "insertion": [], "large-error": [], "refute": []}


def register(*scenarios: str) -> Callable[[ClaimFn], ClaimFn]:
    """Decorator: add a claim function to the claims of ``scenarios``."""
    def add(fn: ClaimFn) -> ClaimFn:
        for s in scenarios:
            CLAIMS.setdefault(s, []).append(fn)
        return fn
    return add


def claim(name: str, statement: str, verdict: str, detail: str, **extra) -> dict:
    """A claim's verdict: ``{"claim", "statement", "verdict", "detail", …}``."""
    return {"claim": name, "statement": statement, "verdict": verdict, "detail": detail, **extra}


def _count(items: list[str]) -> str:
    """``["jam", "jam", "timeout"]`` → ``"2 jam, 1 timeout"``."""
    names = sorted(set(items), key=lambda x: (-items.count(x), x))
    return ", ".join(f"{items.count(x)} {x}" for x in names)


def reason_head(reason: str) -> str:
    """The short form of an outcome's reason: before the first ``:``, without ``at <t> s``."""
    return re.sub(r" at [-\d.]+ s", "", reason.split(":")[0])


def _by_reason(rows: list[dict]) -> str:
    """``"2 lost_target (yaw=100, yaw=135), 1 timeout, too short (gain=0.1)"``."""
    groups: dict[str, list[str]] = {}
    for x in rows:
        groups.setdefault(reason_head(x["outcome_reason"] if "outcome_reason" in x else x["reason"]), []).append(
            x["variant"])
    return ", ".join(f"{len(v)} {k} ({', '.join(dict.fromkeys(v))})" for k, v in groups.items())


def _over_episodes(name: str, statement: str, eps: list, concerns: str, verb: str) -> dict:
    """REFUTED if one episode refutes, CONFIRMED if all support, else UNDECIDED."""
    rows = []
    for label, cfg, r in eps:
        out, why = episode_outcome(r, cfg, concerns)
        rows.append({"variant": label, "seed": r.get("seed"), "outcome": out, "reason": why})
    n = len(rows)
    sup = [x for x in rows if x["outcome"] == SUPPORTS]
    ref = [x for x in rows if x["outcome"] == REFUTES]
    und = [x for x in rows if x["outcome"] == UNDECIDED]
    parts = [f"{len(sup)}/{n} {verb}"]
    if ref:
        parts.append(f"{len(ref)} refute: {_by_reason(ref)}; {ref[0]['variant']} s{ref[0]['seed']}: {ref[0]['reason']}")
    if und:
        parts.append(f"{len(und)} undecided: {_by_reason(und)}")
    if n == 0:
        verdict = UNDECIDED_VERDICT
        parts = ["no episode tests it"]
    else:
        verdict = REFUTED if ref else CONFIRMED if len(sup) == n else UNDECIDED_VERDICT
    return claim(name, statement, verdict, "; ".join(parts), episodes=rows)


@register("cover")
def stable_over_the_box(ctx: Context) -> dict:
    """cover: the design's two-camera combination converges in its error box."""
    eps = ctx.episodes(lambda label: label.endswith("/two"))
    comb = eps[0][1].combination if eps else "?"
    return _over_episodes("stable over the box",
                          f"combination {comb!r} converges to 1 px for calibration errors in the design's box",
                          eps, "convergence", "converged")


def _combined(ctx: Context) -> list:
    return ctx.episodes(lambda label: label == "combined")


@register("insertion")
def stable_in_contact(ctx: Context) -> dict:
    """insertion: the combined law stays stable (no divergence, NaN, torque limit)."""
    return _over_episodes("stable", "the combined vision + force law stays stable in contact",
                          _combined(ctx), "stability", "stable")


@register("insertion")
def inserts(ctx: Context) -> dict:
    """insertion: the combined law inserts from the scenario's start."""
    eps = _combined(ctx)
    start = f" ({eps[0][2].get('initial_translation_mm', float('nan')):.0f} mm off)" if eps else ""
    return _over_episodes("inserts", f"the combined law inserts the peg from the scenario's start{start}",
                          eps, "insertion", "inserted")


@register("large-error")
def inserts_from_envelope(ctx: Context) -> dict:
    """large-error: at least :data:`LARGE_ERROR_SUCCESS` of the episodes insert."""
    eps = _combined(ctx)
    env = ctx.summary.get("envelope")
    where = (f"the envelope {env['lateral_mm']:.3g} mm lateral, {0.5 * env['height_mm']:.3g}–{env['height_mm']:.3g} mm "
             f"above, {env['tilt_deg']:.2g}° ({env['source']})" if env else "Fig. 9's envelope")
    base = _over_episodes(f"inserts from {where}", "", eps, "insertion", "inserted")
    rows = base["episodes"]
    n = len(rows)
    tr = [r.get("initial_translation_mm") for _, _, r in eps if r.get("initial_translation_mm") is not None]
    rot = [r.get("initial_rotation_deg") for _, _, r in eps if r.get("initial_rotation_deg") is not None]
    drawn = (f" (initial errors {min(tr):.0f}–{max(tr):.0f} mm, {min(rot):.1f}–{max(rot):.1f}°)"
             if tr and rot else "")
    statement = f"the combined law inserts from {where} in ≥ {LARGE_ERROR_SUCCESS:.0%} of the episodes{drawn}"
    sup = sum(x["outcome"] == SUPPORTS for x in rows)
    und = sum(x["outcome"] == UNDECIDED for x in rows)
    denied = None if env or not eps else _denied(ctx, eps[0][1].combination)
    if n == 0:
        verdict = UNDECIDED_VERDICT
    elif sup >= LARGE_ERROR_SUCCESS * n:
        verdict = REFUTED if denied else CONFIRMED
    elif sup + und >= LARGE_ERROR_SUCCESS * n:
        verdict = UNDECIDED_VERDICT
    else:
        verdict = CONFIRMED if denied else REFUTED
    bar = f"vs ≥ {LARGE_ERROR_SUCCESS:.0%}"
    if denied:
        base["claim"] = f"does not insert from {where} ({denied['key']})"
        statement = (f"the design does not claim insertion from {where}: by its {denied['key']} verdict "
                     f"{denied['value']:g}/{denied['bound']:g} {denied['unit']} insert, fewer than "
                     f"{LARGE_ERROR_SUCCESS:.0%}; so fewer than {LARGE_ERROR_SUCCESS:.0%} of the episodes insert{drawn}")
        bar = f"vs < {LARGE_ERROR_SUCCESS:.0%}"
        flip = {SUPPORTS: REFUTES, REFUTES: SUPPORTS, UNDECIDED: UNDECIDED}   # an insertion refutes the denial
        base["episodes"] = [{**x, "outcome": flip[x["outcome"]]} for x in rows]
    fails = _count([r["reason"] for _, _, r in eps if r.get("status") != "success"])
    detail = f"{sup}/{n} inserted ({sup / n:.0%} {bar})" if n else "no episode"
    if fails:
        detail += f"; failures: {fails}"
    if und:
        detail += f"; {und} undecided"
    return {**base, "statement": statement, "verdict": verdict, "detail": detail, "threshold": LARGE_ERROR_SUCCESS}


def _denied(ctx: Context, combination: str) -> dict | None:
    """The design's ``insertion_<combination>`` verdict (Fig. 9's envelope) when it says that fewer than
    :data:`LARGE_ERROR_SUCCESS` of the envelope's starts insert (``value / bound``), with its key; None when the
    share is larger (the verdict may fail on one start, or on the force alone: the force has its own claim), or
    the design has no such verdict (a system file states none, and is held to the paper's claim)."""
    key = f"insertion_{combination}"
    v = (getattr(ctx.design.design, "verdicts", None) or {}).get(key)
    if not v or v.get("holds", True):
        return None
    value, bound = float(v.get("value", np.nan)), float(v.get("bound", np.nan))
    if not (np.isfinite(value) and np.isfinite(bound) and bound > 0 and value / bound < LARGE_ERROR_SUCCESS):
        return None
    return {"key": key, "value": value, "bound": bound, "unit": str(v.get("unit", ""))}


@register("insertion", "large-error")
def force_bound(ctx: Context) -> dict:
    """The peak contact force of the combined law stays below the design's ``max_contact_force_N``."""
    f_max = (getattr(ctx.design.design, "assumptions", None) or {}).get("max_contact_force_N")
    name = "force ≤ F_max"
    if f_max is None:
        return claim(name, "peak contact force ≤ the design's bound", UNDECIDED_VERDICT,
                     "the design states no force bound (assumptions.max_contact_force_N)")
    rs = [r for _, _, r in _combined(ctx) if r.get(FORCE_KEY) is not None and np.isfinite(r[FORCE_KEY])]
    st = f"peak contact force (10 ms mean) ≤ F_max = {f_max:g} N"
    if not rs:
        return claim(name, st, UNDECIDED_VERDICT, "no episode measured a force", f_max_N=float(f_max))
    peak = max(float(r[FORCE_KEY]) for r in rs)
    peak_1k = max(float(r.get("peak_force_N") or 0.0) for r in rs)
    over = sum(float(r[FORCE_KEY]) > f_max for r in rs)
    verdict = CONFIRMED if peak <= f_max else REFUTED
    detail = (f"peak {peak:.1f} N {'≤' if verdict == CONFIRMED else '>'} {f_max:g} N "
              f"({over}/{len(rs)} episodes above; 1 kHz peak {peak_1k:.1f} N)")
    return claim(name, st, verdict, detail, f_max_N=float(f_max), peak_N=peak)


def _start_error(cfg: Any) -> np.ndarray:
    """The episode's initial flange error ``[t; θu]`` [m, rad] in the desired flange frame."""
    from toolkit.models import r2thetau

    T = np.asarray(cfg.eTe0, float)
    return np.concatenate([T[:3, 3], np.asarray(r2thetau(T[:3, :3]), float)])


def predict_episode(design: Any, rep: dict, pair: dict, cfg: Any, goal_task: dict | None = None) -> dict:
    """The contact-phase analysis' prediction for one episode (:func:`toolkit.analysis.contact_phase.predict`).

    The episode's own world: its start (``cfg.eTe0``), the peg's axis tilted by its drawn ``normal_tilt_*``
    (the world's :meth:`sims.world.PegHoleSpec.fRp`) and the approach of the image-based loop at its drawn
    calibration (:func:`toolkit.study.contact.vision_task`); the contact gains, μ and the face are those of
    ``pair`` (for the claim ``toolkit.insertion_study(..., worst_case=False)``: the nominal calibration and μ).

    Parameters
    ----------
    design : SimDesign
    rep : dict
        ``toolkit.insertion_study(design.design, ...)`` as the caller built it (the claim: ``worst_case=False``).
    pair : dict
        Its entry for the episode's combination.
    cfg : EpisodeConfig
    goal_task : dict camera → (6,), optional
        The episode's ``ê_i`` at the desired pose (its result's ``goal_task``: the goal taught with pixel
        noise), which moves the approach's goal (:func:`toolkit.vision_task`); default: the episode's own
        (:func:`sims.loop.taught_goal_tasks`, the same draws).
    """
    from toolkit import predict_insertion, vision_task

    from .loop import taught_goal_tasks
    from .world import PegHoleSpec

    system = design.design.system
    e = (cfg.errors or {}).get(pair["sensor"], {})
    fRp = PegHoleSpec(axis_tilt_deg=(e.get("normal_tilt_x_deg", 0.0), e.get("normal_tilt_y_deg", 0.0))).fRp()
    theta = system.errors_from_dict({f"{s}.{k}": v for s, d in (cfg.errors or {}).items() for k, v in d.items()})
    goal = taught_goal_tasks(design, cfg) if goal_task is None else goal_task
    task = vision_task(system, design.design.weights[cfg.combination], theta, goal_task=goal)
    return predict_insertion(pair["gains"], pair["work_piece"], _start_error(cfg), pair["face"], pair["Mv_nominal"],
                             rep["t_r_s"], fRp=fRp, task=task)


@register("insertion", "large-error")
def insertion_region_agrees(ctx: Context) -> dict | None:
    """The analysis' insertion region (toolkit.study.contact) predicts each combined episode's outcome."""
    import toolkit

    eps = _combined(ctx)
    if not isinstance(getattr(ctx.design, "design", None), toolkit.Design):
        return None                      # a stand-in design (tests) has no contact phase
    try:
        rep = toolkit.insertion_study(ctx.design.design, grid=(1, 1, 1), worst_case=False)
    except toolkit.InputError as exc:       # e.g. 2.5-D cameras: no contact-phase analysis to confirm
        return claim("insertion region", "the analysis' contact phase predicts whether each start inserts",
                     UNDECIDED_VERDICT, f"no prediction: {exc}")
    comb = eps[0][1].combination if eps else None
    pair = rep["pairs"].get(comb) if comb else None
    if pair is None:
        return None
    rows = []
    for label, cfg, r in eps:
        pred = predict_episode(ctx.design, rep, pair, cfg, r.get("goal_task"))
        out, why = episode_outcome(r, cfg, "insertion")
        sim = None if out == UNDECIDED else out == SUPPORTS
        rows.append({"variant": label, "seed": r.get("seed"), "predicted": pred["route"],
                     "predicted_inserts": pred["inserts"], "simulated_inserts": sim, "reason": why,
                     "outcome": UNDECIDED if sim is None else SUPPORTS if sim == pred["inserts"] else REFUTES})
    dec = [x for x in rows if x["simulated_inserts"] is not None]
    agree = [x for x in dec if x["outcome"] == SUPPORTS]
    detail = (f"{len(agree)}/{len(dec)} decided episodes as predicted (predicted: "
              f"{_count([x['predicted'] for x in rows])}; simulated: "
              f"{_count(['inserted' if x['simulated_inserts'] else 'not inserted' for x in dec])})")
    if len(dec) < len(rows):
        detail += f"; {len(rows) - len(dec)} undecided"
    verdict = (UNDECIDED_VERDICT if not dec else CONFIRMED if len(agree) == len(dec) and len(dec) == len(rows)
               else REFUTED if len(agree) < len(dec) else UNDECIDED_VERDICT)
    return claim("insertion region", "the analysis' contact phase (toolkit.analysis.contact_phase: the "
                 "approach of the image-based loop at the episode's drawn calibration, normal tilt and taught goal, "
                 "the contact gains and μ at the nominal calibration) predicts whether each start inserts",
                 verdict, detail, episodes=rows)


@register("refute")
def analysis_agrees(ctx: Context) -> dict:
    """refute: the analysis' stable/unstable verdicts agree with the simulated outcomes."""
    rows = ctx.summary.get("refutation")
    if rows is None:
        from .scenarios import refutation_rows

        rows = refutation_rows(ctx.design, ctx.jobs, ctx.results)
    decided = [x for x in rows if x["outcome"] != UNDECIDED]
    agree = [x for x in decided if x["agree_eig"]]
    und = [x for x in rows if x["outcome"] == UNDECIDED]
    dis = [x for x in decided if not x["agree_eig"]]
    if dis:
        verdict = REFUTED
    elif decided:
        verdict = CONFIRMED
    else:
        verdict = UNDECIDED_VERDICT
    detail = f"{len(agree)}/{len(decided)} decided episodes agree (min Re eig test)"
    if dis:
        x = dis[0]
        detail += (f"; disagrees: {x['variant']} s{x['seed']} (analysis "
                   f"{'stable' if x['stable_eig'] else 'unstable'}, {x['outcome_reason']})")
    if und:
        detail += f"; {len(und)} undecided: {_by_reason(und)}"
    return claim("analysis agrees", "the analysis' stability verdicts (min Re eig Σκ M, sampled-data) "
                 "agree with the simulation", verdict, detail,
                 episodes=[{"variant": x["variant"], "seed": x["seed"], "outcome": x["outcome"],
                            "reason": x["outcome_reason"], "agree": x["agree_eig"]} for x in rows])


def judge(scenario: str, design: Any, jobs: Sequence, results: Sequence, summary: dict,
          extra: Sequence[ClaimFn] = ()) -> list[dict]:
    """The verdict on each claim the scenario tests (rules: module docstring).

    Parameters
    ----------
    scenario : str
        ``cover``, ``insertion``, ``large-error`` or ``refute``.
    design : SimDesign
    jobs : list of (variant, EpisodeConfig, keep_traces)
    results : list of dict
        The episodes' results, in the order of ``jobs``.
    summary : dict
        :func:`sims.scenarios.summarize`'s summary of them.
    extra : sequence of callables
        More claim functions ``fn(Context) -> dict | None`` (after the registered ones).

    Returns
    -------
    list of dict
        ``{"claim", "statement", "verdict", "detail", …}`` per claim, ``verdict``
        one of CONFIRMED, REFUTED, UNDECIDED.
    """
    ctx = Context(scenario, design, list(jobs), list(results), summary)
    out = []
    for fn in [*CLAIMS.get(scenario, []), *extra]:
        c = fn(ctx)
        if c is not None:
            out.append(c)
    return out


def overall(claims: Sequence[dict]) -> str:
    """REFUTED if a claim is refuted, CONFIRMED if every claim is (and there is one), else UNDECIDED.

    >>> overall([{"verdict": "CONFIRMED"}, {"verdict": "UNDECIDED"}])
    'UNDECIDED'
    """
    vs = [c["verdict"] for c in claims]
    if REFUTED in vs:
        return REFUTED
    return CONFIRMED if vs and all(v == CONFIRMED for v in vs) else UNDECIDED_VERDICT


def exit_code(verdict: str) -> int:
    """``taskfn simulate``'s exit code: 0 CONFIRMED, 1 otherwise (2, bad input, is the CLI's)."""
    return 0 if verdict == CONFIRMED else 1
