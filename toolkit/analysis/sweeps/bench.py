"""Benchmark of the margin backends against numpy baselines, in one run.

Every entry is measured in the same process, on the same random θ, as the
median of ``repeats`` timings of ``evaluator(θ)`` (the compiled rows'
repetitions interleaved round-robin, so that they share the machine's
phases) (θ in, both quantities of
every output out: "end to end"; wall-clock, and process CPU time, which
measures the work per core when other jobs share the machine). Baselines: (a) the per-point numpy loop
(``loop``) and (b) the batched numpy implementation (``numpy``). Extra
compiled rows isolate where the time goes (M only, M + λ_min) and compare
the characteristic-polynomial min Re eig with the lane QR it replaced
("margins, lane QR"). With several ``isas`` the compiled rows are built
and timed once per instruction-set level (``-march=x86-64-v3`` etc.), so
that AVX2 and AVX-512 code are compared on one machine; every compiled
row names its ISA and the vector width of its library, the run the CPU.
The machine may be shared: compare ratios within one run, not across runs.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Sequence

import numpy as np

from toolkit.errors import InputError
from toolkit.native.evaluate import QUANTITIES, get_evaluator


def _time(fn, th, repeats: int) -> tuple[list[float], list[float]]:
    """Wall and process-CPU seconds of ``repeats`` calls (after a warm-up)."""
    fn(th[: min(len(th), 64)])  # warm-up (first call: allocation, thread start)
    wall, cpu = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        fn(th)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return wall, cpu


def _row(backend, what, detail, m, wall, cpu):
    med = float(np.median(wall))
    cmed = float(np.median(cpu))
    return {"backend": backend, "what": what, "detail": detail, "points": m, "seconds": wall, "cpu_seconds": cpu,
            "seconds_median": med, "points_per_second": m / med,
            "points_per_cpu_second": m / cmed if cmed > 0 else None}


def benchmark(system, n: int = 1_000_000, repeats: int = 5, threads: int = 0, seed: int = 0,
              backends: Sequence[str] = ("compiled", "compiled-exact", "casadi", "numpy", "loop"),
              small: int = 20_000, loop_points: int = 300, isas: Sequence[str] = ("native",)) -> dict:
    """Points per second of each backend (medians of ``repeats``).

    Parameters
    ----------
    system : toolkit.paper.system.System
    n : int
        Points for the compiled backends.
    small : int
        Points for the casadi and batched-numpy backends.
    loop_points : int
        Points for the per-point loop.
    threads : int
        Threads of the compiled / casadi backends (0: all cores).
    isas : sequence of str
        Targets of the compiled rows (:data:`toolkit.native.codegen.ISAS`;
        ``"all"``: every level this machine can execute). A level the
        machine cannot execute is skipped and said in ``isas_skipped``;
        :class:`~toolkit.errors.InputError` if none is left.

    Returns
    -------
    dict with ``rows`` (list of {backend, what, isa, vector_width, points,
    seconds_median, points_per_second, speedup_vs_loop, speedup_vs_numpy}),
    machine info (``cpu_model``, ``isas``, ``isas_skipped``).
    """
    from toolkit.native import codegen

    req = list(codegen.executable_isas()) if list(isas) == ["all"] else list(dict.fromkeys(isas))
    skipped = {i: why for i in req if (why := codegen.isa_support(i)) is not None}
    run_isas = [i for i in req if i not in skipped]
    if not run_isas:
        raise InputError(f"bench: no ISA to run: {'; '.join(skipped.values())}")
    if system.has_25d:
        raise InputError(f"bench: system {system.name!r} has 2.5-D cameras, which have no compiled backend; "
                         "the directional sweep's speed is measured in docs/sweeps.md")
    th = system.box.sample(n, "random", seed)
    rows = []
    # the compiled rows: their repetitions interleaved round-robin (one call of
    # each row in turn), so that every row sees the same phases of a shared
    # machine whose speed drifts over seconds; the others: one row at a time
    timed = []   # (row template, callable, points)
    lanes = {}   # isa -> vector width of its libraries
    for b in backends:
        m = n if b.startswith("compiled") else (loop_points if b == "loop" else min(small, n))
        for isa in (run_isas if b.startswith("compiled") else [None]):
            _add_calls(system, b, isa, threads, m, n, rows, timed, lanes)
    rr = [i for i, t in enumerate(timed) if t[0][0].startswith("compiled")]
    walls = {i: ([], []) for i in rr}
    for i in rr:
        timed[i][1](th[: min(timed[i][2], 64)])  # warm-up
    for _ in range(repeats):
        for i in rr:
            _, fn, m = timed[i]
            c = time.process_time()
            w = time.perf_counter()
            fn(th[:m])
            walls[i][0].append(time.perf_counter() - w)
            walls[i][1].append(time.process_time() - c)
    for i, ((b, what, detail, isa), fn, m) in enumerate(timed):
        row = _row(b, what, detail, m, *(walls[i] if i in walls else _time(fn, th[:m], repeats)))
        rows.append({**row, "isa": isa, "vector_width": lanes.get(isa) if isa else None})
    _ratios(rows, run_isas[0])
    return {
        "system": system.name, "system_sha256": system.source_sha256, "n_params": system.box.dim,
        "outputs": list(system.output_names), "quantities": list(QUANTITIES), "repeats": repeats,
        "threads": threads or os.cpu_count(), "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "cpu_model": codegen.cpu_model(), "isas": run_isas, "isas_skipped": skipped,
        "vector_width": {i: lanes.get(i) for i in run_isas},
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "rows": rows,
    }


def _add_calls(system, b: str, isa: str | None, threads: int, m: int, n: int, rows: list, timed: list,
               lanes: dict) -> None:
    """The timed calls of backend ``b`` (built for ``isa`` if compiled): appended to ``timed``
    as ((backend, what, detail, isa), callable, points); a backend that cannot be built gives an error row."""
    from toolkit.native import codegen

    variants = [("margins", QUANTITIES)]
    if b.startswith("compiled"):
        variants += [("M + lambda_min_sym", ("lambda_min_sym",))]
    for what, q in variants:
        try:
            ev = get_evaluator(system, b, q, threads, **({"isa": isa} if isa else {}))
        except Exception as exc:  # e.g. no compiler
            rows.append({"backend": b, "what": what, "isa": isa, "error": str(exc)})
            continue
        timed.append(((b, what, ev.detail, isa), ev, m))
    if not b.startswith("compiled"):
        return
    lib = codegen.compile_variant(system, "exact" if b == "compiled-exact" else "fast", isa=isa)
    if lib is None:
        return
    lanes[isa] = lib.lanes
    timed.append(((b, "M only", "model alone (no eigenvalues)", isa),
                  lambda x: lib.evaluate(x, threads=threads, lambda_min=False, min_re=False), n))
    timed.append(((b, "margins, lane QR", "min Re eig of every output by the lane QR (the previous "
                   "algorithm), λ_min as in 'margins'", isa),
                  lambda x: lib.evaluate(x, threads=threads, min_re_method="qr-lanes"), n))


def _ratios(rows: list, first_isa: str) -> None:
    """Each row's speed-up over the loop and batched numpy (of ``first_isa``'s run), and each
    margins row's fraction of its own build's ``M only`` row."""
    monly = {(r["backend"], r["isa"]): r["points_per_second"] for r in rows
             if r.get("what") == "M only" and "points_per_second" in r}
    for r in rows:   # how far the eigenvalues are from the model's own cost
        if r.get("what") == "margins" and (r["backend"], r.get("isa")) in monly and "points_per_second" in r:
            r["fraction_of_M_only"] = r["points_per_second"] / monly[(r["backend"], r["isa"])]
    ref = {r["what"] + "|" + r["backend"]: r.get("points_per_second") for r in rows if r.get("isa") in (None, first_isa)}
    loop = ref.get("margins|loop")
    npy = ref.get("margins|numpy")
    for r in rows:
        if "points_per_second" in r:
            r["speedup_vs_loop"] = r["points_per_second"] / loop if loop else None
            r["speedup_vs_numpy"] = r["points_per_second"] / npy if npy else None
