"""JSON-able summaries of the robustness analyses (what the CLI prints, as data).

Each function returns a dict with units; the command line (``taskfn
worst-case | radius | certify | domain``) only renders them.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from toolkit._version import __version__
from toolkit.analysis.robust.certify import DEFAULT_MAX_CELLS, certify
from toolkit.analysis.robust.domain import convergence_domain
from toolkit.analysis.robust.radius import DEFAULT_MAX_SCALE, robustness_radius
from toolkit.analysis.robust.worstcase import DEFAULT_SAMPLES, DEFAULT_STARTS, WorstCaseProblem, worst_case
from toolkit.errors import InputError
from toolkit.io import write_text_atomic
from toolkit.native.codegen import cache_dir
from toolkit.paper.positivity import DEFAULT_MARGIN, SEMIDEFINITE_RTOL, check_margin, sym
from toolkit.paper.system import System

SCHEMA = "taskfn.robust/1"


def _outputs(system: System, outputs: Sequence[str] | None) -> list[str]:
    outs = list(outputs) if outputs else system.output_names
    for o in outs:
        if o not in system.output_names:
            raise InputError(f"unknown subsystem or combination {o!r}; known: {', '.join(system.output_names)}")
    return outs


def _conds(condition: str) -> list[str]:
    if condition == "both":
        return ["sym", "eig"]
    if condition in ("sym", "eig"):
        return [condition]
    raise InputError(f"condition must be 'sym', 'eig' or 'both', got {condition!r}")


def worst_case_report(system: System, outputs: Sequence[str] | None = None, condition: str = "sym", *,
                      scale: float = 1.0, n_samples: int = DEFAULT_SAMPLES, n_starts: int = DEFAULT_STARTS, seed: int = 0) -> dict:
    """Worst case of every output (and condition): ``{"results": [WorstCase.as_dict()…], "time_s"}``."""
    t0 = time.perf_counter()
    res = []
    for o in _outputs(system, outputs):
        P = WorstCaseProblem(system, o)
        for c in _conds(condition):
            res.append(worst_case(system, o, c, scale=scale, n_samples=n_samples, n_starts=n_starts, seed=seed, problem=P).as_dict())
    return {"schema": SCHEMA, "kind": "worst-case", "system": system.name, "scale": scale, "results": res, "time_s": time.perf_counter() - t0}


def radius_report(system: System, outputs: Sequence[str] | None = None, condition: str = "sym", *,
                  margin: float = DEFAULT_MARGIN, max_scale: float = DEFAULT_MAX_SCALE, per_parameter: bool = True) -> dict:
    """Robustness radius of every output: ``{"results": [Radius.as_dict()…]}``."""
    t0 = time.perf_counter()
    res = []
    for o in _outputs(system, outputs):
        for c in _conds(condition):
            res.append(robustness_radius(system, o, condition=c, margin=margin, max_scale=max_scale, per_parameter=per_parameter).as_dict())
    return {"schema": SCHEMA, "kind": "radius", "system": system.name, "results": res, "time_s": time.perf_counter() - t0}


def required_margin(system: System, output: str, margin: float) -> float:
    """The margin ``taskfn certify`` proves for ``output``.

    ``margin``, or for a force sensor with a point contact (semidefinite by design, eq. 27; ``taskfn
    report`` requires the same of it, relative to each sample's ``max|eig|``)
    ``−SEMIDEFINITE_RTOL · max|eig(sym M(θ = 0))|`` whatever ``margin``.

    Returns
    -------
    float
        In the units of ``M`` (1 for a camera, s⁻¹ for a force sensor); −4e-7 s⁻¹ for the default wrist.
    """
    if not system.semidefinite_by_design(output):
        return margin
    M0 = system.evaluate(system.box.nominal()[None, :])[output][0]
    return -SEMIDEFINITE_RTOL * float(np.abs(np.linalg.eigvalsh(sym(M0))).max())


def _certify_one(system: System, output: str, *, margin: float, cells: bool, **kw):
    """One output's certificate at its required margin (:func:`required_margin`) and its JSON."""
    c = certify(system, output, margin=required_margin(system, output, margin), **kw)
    d = c.as_dict(cells=cells)
    if system.semidefinite_by_design(output):
        d["expected"] = "semidefinite"
    return c, d


def certify_report(system: System, outputs: Sequence[str] | None = None, *, params: Sequence[str] | None = None,
                   scale: float = 1.0, margin: float = DEFAULT_MARGIN, max_cells: int = DEFAULT_MAX_CELLS, cells: bool = False):
    """Certificates of every output: ``({"results": [Certificate.as_dict()…]}, [Certificate…])``."""
    margin = check_margin(margin)
    t0 = time.perf_counter()
    unknown = [p for p in params or () if p not in system.box.keys]
    if unknown:
        raise InputError(f"certify --params: unknown parameter {unknown[0]!r}; known: {', '.join(system.box.keys)}")
    if system.has_25d:
        return _certify_report_25d(system, _outputs(system, outputs), params, scale, margin, max_cells, cells, t0)
    certs, results, memo = [], [], {}     # a combination's members are the sensors certified just before
    for o in _outputs(system, outputs):
        ps = None
        if params:
            ps = [p for p in params if p in [system.box.keys[j] for j in WorstCaseProblem(system, o).index]]
            if not ps:
                continue
        c, d = _certify_one(system, o, scale=scale, params=ps, margin=margin, max_cells=max_cells, memo=memo,
                            cells=cells)
        certs.append(c)
        results.append(d)
    if not certs:
        raise InputError("certify: no output depends on the parameters given")
    rep = {"schema": SCHEMA, "kind": "certify", "system": system.name, "scale": scale,
           "results": results, "time_s": time.perf_counter() - t0}
    rep["verdict"] = certify_verdict(rep["results"])
    return rep, certs


def _certify_report_25d(system: System, outs: list[str], params, scale: float, margin: float, max_cells: int,
                        cells: bool, t0: float):
    """``taskfn certify`` of a system with 2.5-D cameras: the outputs with a smooth ``M`` (force sensors, 2-D
    cameras and their combinations) are certified on :meth:`~toolkit.paper.system.System.smooth_part`; an
    output with a 2.5-D camera has no proof (the directional test's minimum over directions is an upper
    bound): it is ``refuted`` when its directional worst case fails, else ``undecided``."""
    from toolkit.analysis.directional import directional_worst_case

    directional = [o for o in outs if _has_25d(system, o)]
    if params and directional:
        raise InputError(f"certify --params: {', '.join(directional)} involve 2.5-D cameras, which have no proof "
                         "(the directional test is sampled over the whole box); give --of among "
                         f"{', '.join(o for o in system.output_names if not _has_25d(system, o)) or 'none'} "
                         "or drop --params")
    smooth = system.smooth_part()
    results, certs = [], []
    for o in outs:
        if o in directional:
            t1 = time.perf_counter()
            wc = directional_worst_case(system, o, scale=scale)
            sens = set(system.combinations.get(o, {o: 1.0}))
            ps = [p for p in system.box.params if p.sensor in sens]
            bad = not wc["margin"] >= margin
            results.append({
                "output": o, "method": "directional", "condition": "directional: mu = min xi^T g(xi) >= margin",
                "margin": margin, "status": "refuted" if bad else "undecided",
                "label": "no proof exists for the directional test (a minimum over a finite set of directions is an "
                         "upper bound of the true one); refuted: the worst case found fails it in a verified "
                         "direction; undecided otherwise",
                "keys": [p.key for p in ps], "units": [p.unit for p in ps], "fixed": {},
                "lo": [p.lo * scale for p in ps], "hi": [p.hi * scale for p in ps],
                "fractions": {"certified": 0.0, "refuted": 0.0, "undecided": 1.0}, "n_cells": 0,
                "complete": False, "worst": {"theta": dict(zip([p.key for p in system.box.params],
                                                              map(float, wc["theta"]))),
                                             "margin": wc["margin"], "direction": list(map(float, wc["direction"]))},
                "time_s": time.perf_counter() - t1})
            continue
        ps = None
        if params:
            ps = [p for p in params if p in [smooth.box.keys[j] for j in WorstCaseProblem(smooth, o).index]]
            if not ps:
                continue
        c, d = _certify_one(smooth, o, scale=scale, params=ps, margin=margin, max_cells=max_cells, cells=cells)
        certs.append(c)
        results.append(d)
    if not results:
        raise InputError("certify: no output depends on the parameters given")
    rep = {"schema": SCHEMA, "kind": "certify", "system": system.name, "scale": scale, "results": results,
           "time_s": time.perf_counter() - t0}
    rep["verdict"] = certify_verdict(rep["results"])
    return rep, certs


def certify_verdict(results: Sequence[dict]) -> dict:
    """One verdict for ``taskfn certify``: ``proven`` only when every cell of every output is certified.

    Per output: ``proven`` (100 % certified), ``refuted`` (a re-verified counterexample in some cell) or
    ``undecided`` (neither, within the cell budget). ``holds`` is True only when every output is proven.
    """
    status = {}
    for r in results:
        f = r["fractions"]
        proven = bool(r.get("complete")) or f["certified"] >= 1.0 - 1e-12   # volumes of halved cells: round-off
        status[r["output"]] = r.get("status") or ("refuted" if f["refuted"] > 0 else "proven" if proven else "undecided")
    failed = [o for o, s in status.items() if s != "proven"]
    return {"holds": not failed, "status": status, "failed": failed}


def camera_outputs(system: System) -> list[str]:
    """Cameras and the combinations made only of cameras (those with a pose domain)."""
    return list(system.cameras) + [c for c, w in system.combinations.items() if all(k in system.cameras for k in w)]


def _has_25d(system: System, output: str) -> bool:
    """Whether an output involves a camera that servoes 2.5-D features."""
    names = system.combinations.get(output, {output: 1.0})
    return any(n in system.cameras and system.cameras[n].is_25d for n in names)


def domain_report(system: System, outputs: Sequence[str] | None = None, *, with_errors: bool = True, **kw):
    """Convergence domains at θ = 0 and at the worst calibration error of the box.

    The worst error is :func:`worst_case`'s (condition sym) for 2-D cameras and the sampled directional
    worst case (:func:`toolkit.analysis.directional.directional_worst_case`) for an output with 2.5-D ones.
    Returns ``({"results": [...]}, [Domain…])``; each result has ``calibration``
    ``"nominal"`` or ``"worst_case"`` (the θ above; for 2.5-D found at the goal, whatever the region's
    ``condition``).
    """
    if "margin" in kw:       # before the worst cases are searched
        kw["margin"] = check_margin(kw["margin"])
    t0 = time.perf_counter()
    outs = list(outputs) if outputs else camera_outputs(system)
    doms, res = [], []
    for o in outs:
        cases = [("nominal", None)]
        if with_errors:
            if _has_25d(system, o):      # no smooth M over the box: the sampled directional worst case
                from toolkit.analysis.directional import directional_worst_case

                cases.append(("worst_case", directional_worst_case(system, o)["theta"]))
            else:
                cases.append(("worst_case", np.array(worst_case(system, o, "sym").theta)))
        for label, th in cases:
            d = convergence_domain(system, o, th, **kw)
            doms.append(d)
            r = d.as_dict()
            r["calibration"] = label
            res.append(r)
    return {"schema": SCHEMA, "kind": "domain", "system": system.name, "results": res, "time_s": time.perf_counter() - t0}, doms


#: bump when the robustness section's content changes for the same inputs (invalidates the result cache)
ROBUST_CACHE_VERSION = 1


#: the code the robustness section's numbers come from (its source text is part of the cache key)
_SOURCES = ("models/*.py", "paper/*.py", "spec/system_file.py", "native/*.py", "analysis/robust/*.py",
            "present/robust_reports.py")


@functools.lru_cache(maxsize=1)
def _sources_sha256() -> str:
    """SHA-256 of the model, analysis and report sources: a code change invalidates the cached sections."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pattern in _SOURCES:
        for f in sorted(root.glob(pattern)):
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _section_key(system: System, n_samples: int, per_parameter: bool) -> str | None:
    """Content key of a robustness section: everything its numbers depend on, or None (no file description)."""
    if not system.raw:
        return None
    import casadi
    import scipy

    law = system.law
    doc = {"v": ROBUST_CACHE_VERSION, "taskfn": __version__, "sources": _sources_sha256(),
           "casadi": casadi.__version__, "numpy": np.__version__, "scipy": scipy.__version__, "raw": system.raw,
           "weights": law.weights, "interaction": law.interaction,
           "damping": {k: np.asarray(v, float).tolist() for k, v in law.damping.items()},
           "n_samples": int(n_samples), "per_parameter": bool(per_parameter)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:32]


def robustness_section(system: System, *, n_samples: int = 1024, per_parameter: bool = True,
                       cache: bool | str = True) -> dict:
    """Worst case and robustness radius of every output, for ``taskfn report``.

    Returns a JSON-able dict ``{"worst_case": [...], "radius": [...]}`` (condition
    ``λ_min(sym M) ≥ margin``, the positivity rule); see :func:`worst_case_report` and :func:`radius_report`.

    ``cache``: ``True`` reuses the section computed before for the same inputs (the system file's content,
    the law's weights, damping and interaction choice, the options, the model and analysis sources, the taskfn,
    CasADi, NumPy and SciPy versions), stored as JSON in ``$TASKFN_CACHE``
    (:func:`toolkit.native.codegen.cache_dir`); ``"refresh"`` computes it again and replaces the stored one;
    ``False`` neither reads nor writes. ``cached`` says whether it was reused. The NLPs and bisections are
    deterministic, so a reused section is the one a new run would compute.
    """
    key = _section_key(system, n_samples, per_parameter) if cache else None
    path = cache_dir() / f"robust_{key}.json" if key else None
    if path is not None and cache != "refresh" and path.exists():
        try:
            sec = json.loads(path.read_text(encoding="utf-8"))
            if isinstance(sec, dict) and {"worst_case", "radius"} <= set(sec):
                return {**sec, "cached": True}
        except (OSError, ValueError):
            pass                                         # unreadable: compute it again
    text = json.dumps(_compute_section(system, n_samples, per_parameter), default=_jsonable)
    if path is not None:
        try:
            write_text_atomic(path, text)
        except OSError:
            pass                                         # a read-only cache costs the reuse only
    return {**json.loads(text), "cached": False}         # the same values a reused section gives


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON-able: {type(x).__name__}")


#: seconds the forked workers of the robustness section may take before it is computed in the process instead
SECTION_TIMEOUT_S = 600.0
#: the system of a forked worker (set by its initializer; inherited memory, nothing pickled)
_WORKER_SYSTEM: System | None = None


def _output_section(system: System, o: str, n_samples: int, per_parameter: bool) -> tuple[dict, dict]:
    """One output's worst case and robustness radius (JSON-able dicts), sharing its built problem."""
    P = WorstCaseProblem(system, o)
    wc = worst_case(system, o, "sym", n_samples=n_samples, n_starts=DEFAULT_STARTS, seed=0, problem=P).as_dict()
    d = robustness_radius(system, o, per_parameter=per_parameter, problem=P).as_dict()
    d.pop("per_parameter", None)
    return wc, d


def _worker_init(system: System) -> None:
    global _WORKER_SYSTEM
    _WORKER_SYSTEM = system


def _worker_task(task: tuple[str, int, bool]) -> tuple[tuple[dict, dict], int]:
    import os

    return _output_section(_WORKER_SYSTEM, *task), os.getpid()


def _run_tasks(system: System, tasks: list, workers: int) -> tuple[list, str]:
    """:func:`_output_section` of every task ``(output, n_samples, per_parameter)``, in order, and how:
    ``"forked"`` (``workers`` processes forked from this one, on Linux: they inherit the system, nothing is
    pickled but the results; the outputs are independent and deterministic, so the results are those of a
    serial run) or ``"serial"`` (here: other platforms, one core, or when a worker failed or did not answer
    within :data:`SECTION_TIMEOUT_S`)."""
    import multiprocessing as mp
    import os
    import sys

    if workers > 1 and len(tasks) > 1 and sys.platform.startswith("linux"):
        pool = mp.get_context("fork").Pool(workers, initializer=_worker_init, initargs=(system,))
        try:
            out = pool.map_async(_worker_task, tasks, chunksize=1).get(timeout=SECTION_TIMEOUT_S)
            pool.close()
            if any(pid != os.getpid() for _, pid in out):
                return [r for r, _ in out], "forked"
        except (mp.TimeoutError, OSError, RuntimeError):
            pass                                    # a worker died or hung: compute it here
        finally:
            pool.terminate()
            pool.join()
    return [_output_section(system, *t) for t in tasks], "serial"


def _compute_section(system: System, n_samples: int, per_parameter: bool) -> dict:
    """The worst case and the radius of every output; the outputs run in parallel on two cores."""
    import os

    t0 = time.perf_counter()
    res, how = _run_tasks(system, [(o, n_samples, per_parameter) for o in system.output_names],
                          min(2, os.cpu_count() or 1))
    return {"label": "found by multistart NLP (worst case) and bisection (radius), re-verified in numpy; not proofs",
            "worst_case": [r[0] for r in res], "radius": [r[1] for r in res], "time_s": time.perf_counter() - t0,
            "workers": how}


def render_robustness(section: dict, console=None, semidefinite=None) -> None:
    """Print the ``robustness`` section of ``taskfn report`` (worst case and radius) as tables.

    ``semidefinite``: the outputs expected to be semi-definite (point-contact force sensors), labelled so.
    """
    from rich import box
    from rich.console import Console
    from rich.table import Table

    con = console or Console()
    t = Table(title="Worst case and robustness radius, λmin(sym M) ≥ 1e-9 (NLP + bisection, re-verified; not "
              "proofs)", box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
    for c, num in (("output", False), ("worst λmin(sym)", True), ("sym M there", False), ("box scale s*", True),
                   ("breaks at", True)):
        t.add_column(c, justify="right" if num else "left", no_wrap=num)
    rad = {r["output"]: r for r in section["radius"]}
    semi = set(semidefinite or ())
    limited = False
    for w in section["worst_case"]:
        r = rad.get(w["output"], {})
        status = r.get("status")
        if status == "fails_at_nominal":
            s_txt = "— (semi exp.)" if w["output"] in semi else "fails at θ = 0"
            b_txt = "—"
        elif status == "holds_to_limit":
            s_txt, b_txt, limited = f"≥ {r.get('scale', float('nan')):.4g} *", "none found", True
        else:
            s_txt = f"{r.get('scale', float('nan')):.4g}"
            b_txt = "—" if r.get("scale_break") is None else f"{r['scale_break']:.4g}"
        t.add_row(w["output"], f"{w['value']:.4g}", w.get("definiteness", ""), s_txt, b_txt)
    con.print(t)
    from toolkit.present.report import print_note

    if limited:
        print_note(con, "  * holds to the search limit: no break found up to this multiple of the box (the largest "
                   "physically possible one, e.g. a scale error reaching −99.9 %, or `taskfn radius --max-scale`)")
    for r in section["radius"]:
        weak = r.get("weakest") or []
        if weak:
            print_note(con, f"  {r['output']}: weakest alone — {weak[0]['text']} ({weak[0]['box_multiple']:.3g} × its bound)")
    if section.get("cached"):
        print_note(con, f"  (this section was computed before for the same inputs, in {section.get('time_s', 0.0):.1f} s, "
                   "and reused from the cache; --recompute runs it again)")
