"""The compiled backend at each vector width, against the previous 8-wide layout, in one run.

Builds the ``compiled`` (fast) library of the default system for every
target this machine can execute — ``native`` (its own width ``W``), each
x86-64 level (``-march=x86-64-v2`` W = 2, ``-v3`` W = 4, ``-v4`` W = 8) —
and, as the baseline, ``native`` with the width forced to 8 doubles
(``-DTASKFN_W=8``: the kernels' layout before the width followed the
target, which on a CPU without AVX-512 the compiler splits into halves).
Times, round-robin (one call of each build in turn, so that all share the
machine's phases), the full margins (both quantities, every output) and
the model alone (``M only``), on the same random θ; medians of
``--repeats``. Two figures per build: margins points/s, and margins / M only (how far
the eigenvalue code is from the model's own cost).

Usage::

    python analyses/bench_isa.py [--points 1000000] [--repeats 9] [--threads 0] [-o analyses/out/bench_isa.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from toolkit.io import write_text_atomic
from toolkit.native import codegen
from toolkit.spec.system_file import load_system


def builds() -> list[tuple[str, tuple[str, ...]]]:
    """(label, flags) of every build this machine executes, the forced 8-wide baseline first."""
    fast = codegen.VARIANTS["fast"]["flags"]
    out = [("native, W forced to 8 (previous layout)", (*fast, "-DTASKFN_W=8"))]
    out += [(isa, codegen.isa_flags(fast, isa)) for isa in codegen.executable_isas()]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("-o", "--output", type=Path, default=Path("analyses/out/bench_isa.json"))
    a = ap.parse_args(argv)
    if codegen.find_compiler() is None:
        print("bench_isa: no C compiler (set $CC or install cc)", file=sys.stderr)
        return 2
    system = load_system()
    th = system.box.sample(a.points, "random", 0)
    opts = {k: v for k, v in codegen.VARIANTS["fast"].items() if k != "flags"}
    libs = [(label, codegen.compile_margins(system, flags=flags, **opts)) for label, flags in builds()]
    calls = []
    for label, lib in libs:
        calls.append((label, "margins", lambda x, lib=lib: lib.evaluate(x, threads=a.threads)))
        calls.append((label, "M only", lambda x, lib=lib: lib.evaluate(x, threads=a.threads, lambda_min=False,
                                                                        min_re=False)))
    for _, _, fn in calls:
        fn(th[:64])   # warm-up
    walls = [[] for _ in calls]
    load0 = os.getloadavg()
    for _ in range(a.repeats):
        for i, (_, _, fn) in enumerate(calls):
            t = time.perf_counter()
            fn(th)
            walls[i].append(time.perf_counter() - t)
    rows = []
    for (label, what, _), w in zip(calls, walls, strict=True):
        lib = dict(libs)[label]
        rows.append({"build": label, "what": what, "vector_width": lib.lanes,
                     "target": codegen.resolved_target(codegen.find_compiler(), lib.flags),
                     "seconds": w, "points_per_second": a.points / float(np.median(w))})
    res = {"cpu_model": codegen.cpu_model(), "points": a.points, "repeats": a.repeats,
           "threads": a.threads or os.cpu_count(), "load_average": [list(load0), list(os.getloadavg())],
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "rows": rows}
    print(f"{res['cpu_model']}, {res['threads']} threads, {a.points} points, medians of {a.repeats}, "
          f"load {load0[0]:.2f} → {os.getloadavg()[0]:.2f}")
    base = rows[0]["points_per_second"]
    for label, _ in libs:
        m = next(r for r in rows if r["build"] == label and r["what"] == "margins")
        mo = next(r for r in rows if r["build"] == label and r["what"] == "M only")
        print(f"  {label:42s} W={m['vector_width']}  margins {m['points_per_second']:.3g}/s "
              f"(× {m['points_per_second'] / base:.2f} of the 8-wide)  M only {mo['points_per_second']:.3g}/s  "
              f"margins/M only {m['points_per_second'] / mo['points_per_second']:.2f}")
    a.output.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(a.output, json.dumps(res, indent=2))
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
