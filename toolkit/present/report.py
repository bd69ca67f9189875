"""The stability report (`taskfn report`) as data.

:func:`build_report` returns a JSON-able dict (documented in
``docs/report.md``); :func:`render_report` prints it with rich. Sections:

* ``nominal`` — zero calibration error: every subsystem's conditions
  (eq. 15, 17, 26), the condition number of each camera's ``L̂*``, the
  eq. (9) residual ``‖C L̂* Ŵ − I‖`` and every combination's ``Σ κ_i M_i``
  (eq. 14; the identity when only cameras are combined);
* ``sampled`` — a first look over the calibration-error box (scrambled
  Sobol points): the smallest margin found, where, the fraction of points
  where each condition holds (``value ≥ DEFAULT_MARGIN``, the positivity
  rule; JSON key ``fraction_positive``), and the parameters that drive it
  (one-at-a-time effect of each parameter at the ends of its range).

These verdicts are *sampled*, not proofs; ``taskfn certify`` proves cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from toolkit._version import __version__
from toolkit.paper.combination import combination_matrix
from toolkit.paper.positivity import (
    SEMIDEFINITE_RTOL,
    classify,
    condition_number,
    holds,
    lambda_min_sym,
    min_real_eig,
    sym,
)
from toolkit.paper.system import System

UNITS = {
    "lambda_min_sym": "1 for cameras, 1/s for force sensors (entries of M; see docs/conventions.md)",
    "min_real_eig": "same as lambda_min_sym",
    "condition_number": "1",
    "eq9_residual": "1 (Frobenius norm)",
    "theta": "file units of each parameter (see 'unit')",
}


def _sensors_of(system: System, name: str) -> set[str]:
    """Sensors whose errors can affect matrix ``name`` (a sensor or a combination)."""
    return set(system.combinations[name]) if name in system.combinations else {name}


def _theta_dict(system: System, theta: np.ndarray, sensors: set[str] | None = None) -> dict[str, dict[str, Any]]:
    """θ as ``{key: {value, unit}}``, restricted to ``sensors`` when given."""
    return {p.key: {"value": float(theta[i]), "unit": p.unit} for i, p in enumerate(system.box.params)
            if sensors is None or p.sensor in sensors}


def nominal_section(system: System) -> dict[str, Any]:
    """Conditions at zero calibration error (eq. 9, 14, 15, 17, 26)."""
    th0 = system.box.nominal()
    Ms = system.evaluate(th0[None, :])
    errs = system.split(th0)
    subs: dict[str, Any] = {}
    for name, s in system.subsystems.items():
        v = classify(Ms[name][0]).as_dict()
        v["kind"] = s.kind
        if s.kind == "camera":
            m = s.matrices(errs[name])
            v["condition_number"] = condition_number(np.asarray(m["L_hat_star"]))
            v["n_points"] = s.n_points
        else:
            v["note"] = ("point contact: M_f = (k/b) n nᵀ acts along n alone (eq. 27), "
                         "positive semi-definite of rank 1" if s.contact.kind == "point" else
                         f"{len(s.contact.points)}-point contact, full wrench")
        subs[name] = v
    combos: dict[str, Any] = {}
    for cname, w in system.combinations.items():
        names = list(w)
        Whats, Lhats = [], []
        for n in names:
            s = system.subsystems[n]
            if s.kind == "camera":
                m = s.matrices(errs[n])
                Whats.append(np.asarray(m["W_hat"]))
                Lhats.append(np.asarray(m["L_hat_star"]))
            else:
                m = s.matrices(errs[n], system.law.damping[n])
                Whats.append(np.asarray(m["W_hat"]))
                Lhats.append(np.asarray(m["B"]))  # C_f = B⁻¹: L̂_f = B
        C = combination_matrix([w[n] for n in names], Whats, Lhats)
        LW = np.vstack([L @ W for L, W in zip(Lhats, Whats)])
        eq9 = float(np.linalg.norm(C @ LW - np.eye(6)))
        M = Ms[cname][0]
        v = classify(M).as_dict()
        v["eq9_residual"] = eq9
        v["identity_residual"] = float(np.linalg.norm(M - np.eye(6)))
        v["weights"] = dict(w)
        combos[cname] = v
    return {"subsystems": subs, "combinations": combos}


def sampled_section(system: System, n_samples: int = 4096, seed: int = 0, method: str = "sobol") -> dict[str, Any]:
    """Conditions over ``n_samples`` points of the calibration-error box."""
    box = system.box
    thetas = box.sample(n_samples, method=method, seed=seed)
    Ms = system.evaluate(thetas)
    out: dict[str, Any] = {"n_samples": int(n_samples), "method": method, "seed": int(seed), "verdict": "sampled", "results": {}}
    # one-at-a-time drivers: each parameter at lo and hi, the others nominal
    oat = []
    for i, p in enumerate(box.params):
        for val in (p.lo, p.hi):
            th = box.nominal()
            th[i] = val
            oat.append(th)
    oat_M = system.evaluate(np.array(oat)) if oat else {}
    nominal = system.evaluate(box.nominal()[None, :])
    for name in system.output_names:
        lam = lambda_min_sym(Ms[name])
        rev = min_real_eig(Ms[name])
        i = int(np.argmin(lam))
        j = int(np.argmin(rev))
        scale = np.abs(np.linalg.eigvalsh(sym(Ms[name]))).max(axis=-1)
        psd = lam >= -SEMIDEFINITE_RTOL * scale
        sensors = _sensors_of(system, name)
        res: dict[str, Any] = {
            "lambda_min_sym": {"min": float(lam[i]), "at": _theta_dict(system, thetas[i], sensors),
                               "fraction_positive": float(np.mean(holds(lam))),
                               "fraction_semidefinite": float(np.mean(psd))},
            "min_real_eig": {"min": float(rev[j]), "at": _theta_dict(system, thetas[j], sensors),
                             "fraction_positive": float(np.mean(holds(rev)))},
        }
        if oat:
            lam_oat = lambda_min_sym(oat_M[name]).reshape(-1, 2)
            lam0 = float(lambda_min_sym(nominal[name])[0])
            drivers = []
            for k, p in enumerate(box.params):
                if p.sensor not in sensors:
                    continue
                worst = int(np.argmin(lam_oat[k]))
                drop = lam0 - float(lam_oat[k, worst])
                if drop > 1e-12 * max(1.0, abs(lam0)):
                    drivers.append({"parameter": p.key, "at": float((p.lo, p.hi)[worst]), "unit": p.unit,
                                    "lambda_min_sym": float(lam_oat[k, worst]), "drop": drop})
            drivers.sort(key=lambda d: -d["drop"])
            res["drivers"] = drivers[:6]
        out["results"][name] = res
    return out


def build_report(system: System, n_samples: int | None = None, seed: int = 0, method: str = "sobol",
                 robust: bool = True, cache: bool | str = True) -> dict[str, Any]:
    """The full report as a JSON-able dict (see ``docs/report.md``).

    ``robust``: add the ``robustness`` section (worst case and robustness
    radius, :func:`toolkit.present.robust_reports.robustness_section`);
    ``cache``: reuse that section when it was computed before for the same inputs (``"refresh"``: compute it
    again and store it; ``False``: neither read nor write). ``n_samples``: default 4096. A system with 2.5-D
    cameras gets the directional report instead (:func:`toolkit.present.report25d.build_report_25d`,
    ``kind = "directional"``; ``n_samples`` default 64 there, no robustness section).

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> rep = build_report(load_system(), n_samples=256, robust=False)
    >>> rep["nominal"]["subsystems"]["wrist"]["definiteness"]
    'semidefinite'
    >>> rep["sampled"]["results"]["cover"]["lambda_min_sym"]["fraction_positive"]   # λ_min ≥ DEFAULT_MARGIN
    1.0
    """
    from .report25d import DEFAULT_SAMPLES_25D, build_report_25d, has_25d

    if has_25d(system):
        return build_report_25d(system, n_samples or DEFAULT_SAMPLES_25D, seed, method)
    n_samples = n_samples or 4096
    rep = {
        "taskfn_version": __version__,
        "system": {
            "name": system.name,
            "file": system.source,
            "sha256": system.source_sha256,
            "sensors": {n: s.kind for n, s in system.subsystems.items()},
            "combinations": {k: dict(v) for k, v in system.combinations.items()},
            "gain_per_s": system.gain,
            "error_parameters": [{"key": p.key, "lo": p.lo, "hi": p.hi, "unit": p.unit} for p in system.box.params],
        },
        "units": UNITS,
        "nominal": nominal_section(system),
        "sampled": sampled_section(system, n_samples, seed, method),
    }
    if robust:
        from .robust_reports import robustness_section

        rep["robustness"] = robustness_section(system, cache=cache)
    rep["verdict"] = verdict_section(system, rep)
    return rep


def verdict_section(system: System, rep: dict[str, Any]) -> dict[str, Any]:
    """The report's one verdict: every required condition over the sampled set (and the worst case found).

    Required, for every camera and every combination: ``λ_min(sym M) ≥ margin`` (eq. 17 with P = I, the
    positivity rule) on every sample and at the nominal point, and at the worst case the NLP finds when the
    ``robustness`` section is present. A force sensor with a point contact is *expected* to be semi-definite
    (rank 1, eq. 27): its requirement is ``λ_min(sym M) ≥ −1e-9·max|eig|`` (never indefinite); the combination
    supplies the other directions. Returns ``{"holds", "failed", "conditions", "established", "next"}``.
    """
    wc = {w["output"]: w for w in rep.get("robustness", {}).get("worst_case", [])}
    conds = []
    for name, res in rep["sampled"]["results"].items():
        lam = res["lambda_min_sym"]
        nom = rep["nominal"]["subsystems"].get(name) or rep["nominal"]["combinations"].get(name)
        if system.semidefinite_by_design(name):
            ok = lam["fraction_semidefinite"] == 1.0 and nom["definiteness"] != "indefinite"
            conds.append({"output": name, "expected": "semidefinite", "holds": bool(ok),
                          "condition": "λmin(sym M) ≥ 0 (rank-1 point contact, eq. 27: semi-definite expected)",
                          "value": lam["min"], "fraction": lam["fraction_semidefinite"]})
            continue
        ok = lam["fraction_positive"] == 1.0 and holds(nom["lambda_min_sym"])
        value = lam["min"]
        w = wc.get(name)
        if w is not None:
            ok = ok and bool(holds(w["value"]))
            value = min(value, w["value"])
        conds.append({"output": name, "expected": "positive", "holds": bool(ok),
                      "condition": "λmin(sym M) ≥ 1e-9 (eq. 17, P = I)", "value": float(value),
                      "fraction": lam["fraction_positive"]})
    failed = [c["output"] for c in conds if not c["holds"]]
    n_s = rep["sampled"]["n_samples"]
    how = (f"sampled ({n_s} {rep['sampled']['method']} point{'s' * (n_s != 1)}) and the nominal point"
           + (", worst case by multistart NLP" if wc else "") + ": found, not proven")
    nxt = (["taskfn certify [SYSTEM] --of NAME: prove the condition on the whole box (--params A,B: on a slice)",
            "taskfn check [SYSTEM]: the file's design (gain, damping, contact forces, insertion), not part of "
            "this report",
            "taskfn tune [SYSTEM] -o design/: gains, damping and dead-zones with their margins"] if not failed else
           [f"taskfn worst-case [SYSTEM] --of {failed[0]}: the worst calibration error",
            f"taskfn radius [SYSTEM] --of {failed[0]}: how far the box holds before the condition breaks"])
    return {"holds": not failed, "failed": failed, "conditions": conds, "established": how, "next": nxt}


def _unit(u: str) -> str:
    return "" if u == "1" else f" {u}"


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _g(x: float) -> str:
    """Three significant digits, for residuals and tiny values (``9.2e-13``)."""
    return f"{x:.2g}" if x != 0 and abs(x) < 1e-3 else f"{x:.4g}"


def print_note(con, text: str) -> None:
    """A note under a table: indented two columns, wrapped at the console's width with its continuation
    lines indented four (plain text, no rich markup)."""
    import textwrap

    body = text[2:] if text.startswith("  ") else text
    con.print(textwrap.fill(body, width=max(con.width, 40), initial_indent="  ", subsequent_indent="    ",
                            break_long_words=False, break_on_hyphens=False), markup=False, soft_wrap=True)


def _sobol_note(con, smp: dict) -> None:
    """One line when the Sobol' sample is not a power of 2 (scipy's warning, said plainly)."""
    n_s = int(smp["n_samples"])
    if smp["method"] == "sobol" and n_s & (n_s - 1):
        print_note(con, f"  {n_s} is not a power of 2: Sobol' points are balanced in sets of 2^k only "
                   f"(e.g. --samples {2 ** max(1, round(np.log2(n_s)))})")


def render_report(rep: dict[str, Any], console=None) -> None:
    """Print a report dict as tables that fit 80 columns (numbers never cut; long texts as lines below)."""
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = console or Console()     # the width of the terminal or COLUMNS, else 80 (as every command's console)

    def table(title: str, cols: Sequence[str], numeric: Sequence[bool]) -> Table:
        t = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
        for c, num in zip(cols, numeric):
            t.add_column(c, justify="right" if num else "left", no_wrap=num)
        return t

    s = rep["system"]
    con.print(f"[bold]taskfn report[/] — {escape(s['name'])}  ({escape(str(s['file']))})")
    con.print(f"sensors: {', '.join(f'{n} ({k})' for n, k in s['sensors'].items())};  λ = {s['gain_per_s']:g} 1/s;  "
              f"{len(s['error_parameters'])} calibration-error parameters")
    nom = rep["nominal"]
    t = table("Nominal (zero calibration error): subsystems, eq. (15), (17), (26)",
              ("subsystem", "kind", "λmin(sym M)", "min Re eig", "rank", "definiteness", "cond L̂*"),
              (False, False, True, True, True, False, True))
    for n, v in nom["subsystems"].items():
        t.add_row(n, v["kind"], _g(v["lambda_min_sym"]), _g(v["min_real_eig"]), str(v["rank"]), v["definiteness"],
                  _fmt(v["condition_number"]) if "condition_number" in v else "—")
    con.print(t)
    for n, v in nom["subsystems"].items():
        if "note" in v:
            print_note(con, f"  {n}: {v['note']}")
    t = table("Nominal combinations Σ κ_i M_i, eq. (9), (14)",
              ("combination", "λmin(sym)", "min Re λ", "definiteness", "eq. 9 resid.", "‖Σκ M − I‖"),
              (False, True, True, False, True, True))
    for n, v in nom["combinations"].items():
        cams = all(k in nom["subsystems"] and nom["subsystems"][k]["kind"] == "camera" for k in v["weights"])
        t.add_row(n, _g(v["lambda_min_sym"]), _g(v["min_real_eig"]), v["definiteness"], _g(v["eq9_residual"]),
                  _g(v["identity_residual"]) if cams else "— (force)")
    con.print(t)
    for n, v in nom["combinations"].items():
        print_note(con, f"  {n}: κ = " + ", ".join(f"{k} {w:g}" for k, w in v["weights"].items()))
    print_note(con, "  eq. 9 resid. = ‖C L̂*Ŵ − I‖ (Frobenius)")
    smp = rep["sampled"]
    semi = {c["output"] for c in rep.get("verdict", {}).get("conditions", []) if c["expected"] == "semidefinite"}
    t = table(f"Over the calibration-error box ({smp['n_samples']} {smp['method']} samples, seed {smp['seed']}; "
              "sampled, not proven)",
              ("matrix", "min λmin(sym)", "holds", "≥ 0 (semi)", "min Re eig", "holds"),
              (False, True, True, True, True, True))
    for n, v in smp["results"].items():
        t.add_row(n, _g(v["lambda_min_sym"]["min"]),
                  "semi exp." if n in semi else f"{100 * v['lambda_min_sym']['fraction_positive']:.1f} %",
                  f"{100 * v['lambda_min_sym']['fraction_semidefinite']:.1f} %", _g(v["min_real_eig"]["min"]),
                  "—" if n in semi else f"{100 * v['min_real_eig']['fraction_positive']:.1f} %")
    con.print(t)
    _sobol_note(con, smp)
    if semi:
        print_note(con, f"  semi exp.: {', '.join(sorted(semi))} — a point contact is semi-definite by design (eq. 27); "
                   "its requirement is ≥ 0 (semi)")
    for n, v in smp["results"].items():
        dr = "; ".join(f"{d['parameter']}={d['at']:g}{_unit(d['unit'])} (−{d['drop']:.3g})" for d in v.get("drivers", [])[:3])
        if dr:
            print_note(con, f"  main drivers of {n} (one at a time): {dr}")
    span = {p["key"]: max(abs(p["lo"]), abs(p["hi"]), 1e-300) for p in s["error_parameters"]}
    for n, v in smp["results"].items():
        at = v["lambda_min_sym"]["at"]
        big = sorted(((k, d) for k, d in at.items() if d["value"] != 0.0), key=lambda kd: -abs(kd[1]["value"]) / span[kd[0]])
        print_note(con, f"  worst sample for {n} (largest relative errors): "
                   + ", ".join(f"{k}={d['value']:.3g}{_unit(d['unit'])}" for k, d in big[:4])
                   + (f" (+{len(big) - 4} more)" if len(big) > 4 else ""))
    for extra in rep.get("extra_sections", []):
        renderer = extra.get("render")
        if callable(renderer):
            renderer(rep, con)


def render_verdict(rep: dict[str, Any], console=None) -> None:
    """Print the report's verdict: one line per failing condition, the overall PASS / FAIL line, what to run next.

    The verdict lines are never wrapped (one line each, for ``grep``)."""
    from rich.console import Console
    from rich.markup import escape

    con = console or Console()
    v = rep["verdict"]
    for c in v["conditions"]:
        if not c["holds"]:
            share = "semi-definite" if c["expected"] == "semidefinite" else "holds"
            con.print(escape(f"FAIL  {c['output']}: {c['condition']}: min {c['value']:.4g}, "
                             f"{share} on {100 * c['fraction']:.1f} % of the samples"), soft_wrap=True)
    n = len(v["conditions"])
    if v["holds"]:
        semi = [c["output"] for c in v["conditions"] if c["expected"] == "semidefinite"]
        con.print(escape(f"PASS  every stability condition holds ({n} matrices"
                         + (f"; {', '.join(semi)} semi-definite as expected" if semi else "") + f"): {v['established']}"), soft_wrap=True)
    else:
        con.print(escape(f"FAIL  {len(v['failed'])} of {n} stability conditions fail: {', '.join(v['failed'])} "
                         f"({v['established']})"), soft_wrap=True)
    for x in v["next"]:
        con.print("next: " + escape(x), soft_wrap=True)
