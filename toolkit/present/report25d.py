"""`taskfn report` for a system with 2.5-D cameras: the directional test at the nominal point and over samples.

A 2.5-D camera's task has no Jacobian at its goal under an intrinsic error
(:mod:`toolkit.analysis.directional`), so the report's condition for every
output is the directional margin ``μ = min over unit ξ of ξᵀ g(ξ) ≥ 1e-9``
(for a linear ``g = M ξ`` it is ``λ_min(sym M)``, the test of eq. 13-17). The
sampled look uses fewer points than the 2-D report (each needs the
controller's homography pipeline for every direction); the worst sample of
each output is refined. No robustness section (worst case by NLP, radius):
those need a smooth ``M``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from toolkit._version import __version__
from toolkit.analysis.directional import directional_margin, directional_margins, unit_directions
from toolkit.paper.positivity import DEFAULT_MARGIN, holds
from toolkit.paper.system import System

#: samples of the error box in a 2.5-D report (each costs ≈ 0.1 s per camera)
DEFAULT_SAMPLES_25D = 64
#: tolerance of a semi-definite output's directional margin (the one-sided differences' O(h) and rounding)
SEMIDEFINITE_TOL = 1e-6


def has_25d(system: System) -> bool:
    """Whether a camera of the system servoes 2.5-D features (:attr:`~toolkit.paper.system.System.has_25d`)."""
    return system.has_25d


def _theta_dict(system: System, theta: np.ndarray) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for p, v in zip(system.box.params, theta):
        if v != 0.0:
            out.setdefault(p.sensor, {})[p.name] = float(v)
    return out


def build_report_25d(system: System, n_samples: int = DEFAULT_SAMPLES_25D, seed: int = 0,
                     method: str = "sobol") -> dict[str, Any]:
    """The report of a system with 2.5-D cameras as a JSON-able dict (``kind = "directional"``, docs/report.md)."""
    t0 = time.perf_counter()
    D = unit_directions(seed=seed)
    th0 = system.box.nominal()
    nominal = {o: directional_margin(system, o, th0, D)["margin"] for o in system.output_names}
    thetas = system.box.sample(int(n_samples), method=method, seed=seed)
    rows = [directional_margins(system, th, D) for th in thetas]
    sampled = {}
    for o in system.output_names:
        v = np.array([r[o] for r in rows])
        i = int(np.argmin(v))
        refined = directional_margin(system, o, thetas[i], D)
        worst = min(float(v[i]), refined["margin"])
        ok = v >= -SEMIDEFINITE_TOL if system.semidefinite_by_design(o) else holds(v)
        sampled[o] = {"min": worst, "at": _theta_dict(system, thetas[i]), "fraction": float(np.mean(ok)),
                      "direction": refined["direction"].tolist()}
    rep = {"taskfn_version": __version__, "kind": "directional",
           "system": {"name": system.name, "file": system.source, "sha256": system.source_sha256,
                      "sensors": {n: (s.kind if s.kind != "camera" else f"camera ({s.features})")
                                  for n, s in system.subsystems.items()},
                      "combinations": {k: dict(v) for k, v in system.combinations.items()},
                      "gain_per_s": system.gain},
           "condition": "μ = min over unit twists ξ of ξᵀ g(ξ) ≥ 1e-9, g the one-sided derivative of ê at the goal",
           "nominal": nominal,
           "sampled": {"n_samples": int(n_samples), "method": method, "seed": int(seed), "directions": len(D),
                       "results": sampled},
           "time_s": time.perf_counter() - t0}
    rep["verdict"] = _verdict(system, rep)
    return rep


def _verdict(system: System, rep: dict[str, Any]) -> dict[str, Any]:
    conds = []
    for o, r in rep["sampled"]["results"].items():
        semi = system.semidefinite_by_design(o)
        nom = rep["nominal"][o]
        ok = r["fraction"] == 1.0 and (nom >= -SEMIDEFINITE_TOL if semi else bool(holds(nom))) and \
            (r["min"] >= -SEMIDEFINITE_TOL if semi else bool(holds(r["min"])))
        conds.append({"output": o, "expected": "semidefinite" if semi else "positive", "holds": bool(ok),
                      "condition": ("μ ≥ 0 (rank-1 point contact, eq. 27: semi-definite expected)" if semi else
                                    f"μ = min ξᵀ g(ξ) ≥ {DEFAULT_MARGIN:g} (directional test, 2.5-D)"),
                      "value": float(min(r["min"], nom)), "fraction": r["fraction"]})
    failed = [c["output"] for c in conds if not c["holds"]]
    s = rep["sampled"]
    how = (f"sampled ({s['n_samples']} {s['method']} points × {s['directions']} directions, the worst refined) and "
           "the nominal point, directional test: found, not proven")
    nxt = ([f"taskfn simulate {system.source or 'SYSTEM'} --scenario cover: the 2.5-D controller in the loop"]
           if not failed else
           [f"reduce the calibration-error box of the sensors of {failed[0]!r}: the directional test fails there"])
    return {"holds": not failed, "failed": failed, "conditions": conds, "established": how, "next": nxt}


def render_report_25d(rep: dict[str, Any], console=None) -> None:
    """Print a 2.5-D report's table: nominal and sampled directional margins per output (80 columns)."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    con = console or Console()
    sysd = rep["system"]
    con.print(f"system {sysd['name']} ({sysd['file'] or 'in memory'}): 2.5-D cameras — the directional test "
              "(docs/report.md)", soft_wrap=True)
    t = Table(title=f"μ = min ξᵀ g(ξ) over unit twists, nominal and over {rep['sampled']['n_samples']} samples",
              box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
    for c, num in (("output", False), ("kind", False), ("nominal μ", True), ("sampled min μ", True),
                   ("holds on", True)):
        t.add_column(c, justify="right" if num else "left", no_wrap=num)
    kinds = {**sysd["sensors"], **{c: "combination" for c in sysd["combinations"]}}
    for o, r in rep["sampled"]["results"].items():
        t.add_row(o, kinds.get(o, ""), f"{rep['nominal'][o]:.4g}", f"{r['min']:.4g}", f"{100 * r['fraction']:.1f} %")
    con.print(t)
    con.print("  g: the one-sided derivative of the controller's ê at the goal (no Jacobian exists under an "
              "intrinsic error); for a linear g = M ξ, μ = λmin(sym M)")
