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
("margins, lane QR").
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
              small: int = 20_000, loop_points: int = 300) -> dict:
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

    Returns
    -------
    dict with ``rows`` (list of {backend, what, points, seconds_median,
    points_per_second, speedup_vs_loop, speedup_vs_numpy}), machine info.
    """
    if system.has_25d:
        raise InputError(f"bench: system {system.name!r} has 2.5-D cameras, which have no compiled backend; "
                         "the directional sweep's speed is measured in docs/sweeps.md")
    th = system.box.sample(n, "random", seed)
    rows = []
    # the compiled rows: their repetitions interleaved round-robin (one call of
    # each row in turn), so that every row sees the same phases of a shared
    # machine whose speed drifts over seconds; the others: one row at a time
    timed = []   # (row template, callable, points)
    for b in backends:
        m = n if b.startswith("compiled") else (loop_points if b == "loop" else min(small, n))
        variants = [("margins", QUANTITIES)]
        if b.startswith("compiled"):
            variants += [("M + lambda_min_sym", ("lambda_min_sym",))]
        for what, q in variants:
            try:
                ev = get_evaluator(system, b, q, threads)
            except Exception as exc:  # e.g. no compiler
                rows.append({"backend": b, "what": what, "error": str(exc)})
                continue
            timed.append(((b, what, ev.detail), ev, m))
        if b.startswith("compiled"):
            from toolkit.native import codegen

            lib = codegen.compile_variant(system, "exact" if b == "compiled-exact" else "fast")
            if lib is not None:
                timed.append(((b, "M only", "model alone (no eigenvalues)"),
                              lambda x, lib=lib: lib.evaluate(x, threads=threads, lambda_min=False, min_re=False), n))
                timed.append(((b, "margins, lane QR", "min Re eig of every output by the lane QR (the previous "
                               "algorithm), λ_min as in 'margins'"),
                              lambda x, lib=lib: lib.evaluate(x, threads=threads, min_re_method="qr-lanes"), n))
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
    for i, ((b, what, detail), fn, m) in enumerate(timed):
        rows.append(_row(b, what, detail, m, *(walls[i] if i in walls else _time(fn, th[:m], repeats))))
    ref = {r["what"] + "|" + r["backend"]: r.get("points_per_second") for r in rows}
    loop = ref.get("margins|loop")
    npy = ref.get("margins|numpy")
    for r in rows:
        if "points_per_second" in r:
            r["speedup_vs_loop"] = r["points_per_second"] / loop if loop else None
            r["speedup_vs_numpy"] = r["points_per_second"] / npy if npy else None
    return {
        "system": system.name, "system_sha256": system.source_sha256, "n_params": system.box.dim,
        "outputs": list(system.output_names), "quantities": list(QUANTITIES), "repeats": repeats,
        "threads": threads or os.cpu_count(), "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "rows": rows,
    }
