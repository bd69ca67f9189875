"""`taskfn sweep`, `taskfn bench`, `taskfn plot`: sweeps of the calibration-error space.

Thin: parse, call :mod:`toolkit.analysis.sweeps`, print with rich. Everything printed
is in the results (``summary`` attribute of the NetCDF file) or in the JSON
of ``--json``. Each command is a module-level function (importable and
testable); :func:`register` adds them to the ``taskfn`` application.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path

import typer

from toolkit.errors import InputError
from toolkit.spec.system_file import load_system

from ._common import (
    MARGIN_OPT,
    SYSTEM_ARG,
    check_output_path,
    console,
    emit_json,
    finite,
    fits,
    key_values,
    si,
    sig3,
    split_list,
)

# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

def sweep(
    system: Path | None = SYSTEM_ARG,
    params: str | None = typer.Option(None, "--params", help="Comma-separated parameters to vary (sensor.name); samples: default all."),
    grid: str | None = typer.Option(None, "--grid", help="Full-factorial grid: points per parameter, e.g. 200,200 (or one count for all); 1 = the nominal value 0."),
    samples: int | None = typer.Option(None, "--samples", min=1, help="Number of quasi-random samples."),
    method: str = typer.Option("sobol", "--method", help="Sampler: sobol, lhs or random (scipy.stats.qmc)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sampler seed."),
    fix: list[str] | None = typer.Option(None, "--fix", help="Hold parameters at values: key=value[,key=value] (file units)."),
    ranges: list[str] | None = typer.Option(None, "--range", help="Grid range of a varied parameter instead of the box's: key=lo:hi (file units)."),
    output: Path = typer.Option(..., "-o", "--output", help="Results file (NetCDF); checkpoints in <file>.parts/."),
    chunk: int | None = typer.Option(None, "--chunk", min=1, help="Points per chunk (default 131072; 32 for a system with 2.5-D cameras)."),
    backend: str = typer.Option("auto", "--backend", help="auto, compiled, compiled-exact, casadi, numpy or loop."),
    quantities: str | None = typer.Option(None, "--quantities", help="lambda_min_sym and/or min_real_eig (default both); a system with 2.5-D cameras: directional (its only one)."),
    margin: float = MARGIN_OPT,
    threads: int = typer.Option(0, "--threads", min=0, help="Threads per chunk (0: all cores in-process, 1 per worker on a cluster; a 2.5-D system: one core per worker, use --workers)."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Start a local Dask cluster with N workers."),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Address of an existing Dask scheduler."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted sweep from its checkpoints."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Discard an existing result / checkpoints."),
    store_theta: bool = typer.Option(False, "--store-theta", help="Also write θ of every sample point (default: regenerated from the design and seed, toolkit.analysis.sweeps.sample_points)."),
    map_out: Path | None = typer.Option(None, "--map", help="Also write a map (PNG/SVG) of a 2-D grid slice."),
    map_output: str | None = typer.Option(None, "--of", "--map-output",
                                           help="Output shown by --map (default: the first combination; --map-output: the former spelling)."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary and run statistics as JSON."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Evaluate λ_min(sym M) and min Re eig(M) of every subsystem and combination over a grid or samples (2.5-D cameras: the directional margin)."""
    from toolkit.analysis.sweeps import summary_of
    from toolkit.present.sweep_plots import plot_slice

    if (grid is None) == (samples is None):
        raise InputError("give exactly one of --grid COUNTS or --samples N")
    sysobj = load_system(system)
    design = _design(params, grid, samples, method, seed, fix, ranges)
    qs = _checked_before_start(sysobj, design, quantities, backend)
    check_output_path(output)
    if map_out is not None:
        check_output_path(map_out)
        _check_map_possible(design)
    libs = _compiled_libraries()
    ds = _run_with_progress(sysobj, design, output, quiet or json_out, chunk=chunk, backend=backend, quantities=qs,
                            margin=margin, threads=threads, workers=workers, scheduler=scheduler, resume=resume,
                            overwrite=overwrite, store_theta=store_theta)
    summary = summary_of(ds)
    run = json.loads(ds.attrs["run"])
    res = {"output": str(output), "backend": ds.attrs["backend"], "design": json.loads(ds.attrs["design"]),
           "summary": summary, "run": run}
    if map_out is not None:
        mo = map_output or (list(sysobj.combinations) or sysobj.output_names)[0]
        res["map"] = plot_slice(ds, map_out, mo)
    ds.close()
    if json_out:
        print(json.dumps(res, indent=2))
        return
    _print_sweep(sysobj, design, res, compiled=bool(_compiled_libraries() - libs))


def _design(params: str | None, grid: str | None, samples: int | None, method: str, seed: int,
            fix: list[str] | None, ranges: list[str] | None):
    """The :class:`~toolkit.analysis.sweeps.SweepDesign` of the options (not yet validated against the box)."""
    from toolkit.analysis.sweeps import grid_design, sample_design

    keys = split_list(params)
    fixed = key_values(fix, "--fix")
    if grid is None:
        if ranges:
            raise InputError("--range applies to --grid only")
        return sample_design(samples, method, seed, keys, fixed)
    if not keys:
        raise InputError("--grid needs --params")
    try:
        counts = [int(c) for c in split_list(grid)]
    except ValueError:
        raise InputError(f"--grid: expected integers, got {grid!r}") from None
    if len(counts) == 1:
        counts = counts * len(keys)
    return grid_design(keys, counts, fixed, _grid_ranges(ranges))


def _check_map_possible(design) -> None:
    """``--map`` needs a grid with ≥ 2 points on two parameters (a 1-point axis is a held nominal value)."""
    if design.kind != "grid":
        raise InputError("--map needs a grid sweep (--grid COUNTS), not --samples")
    wide = [k for k, c in zip(design.params, design.counts) if int(c) >= 2]
    if len(wide) < 2:
        raise InputError(f"--map needs ≥ 2 grid points on two parameters, got --grid "
                         f"{','.join(str(int(c)) for c in design.counts)} over {','.join(design.params)} "
                         f"(a 1-point axis is the nominal value 0)")


def _grid_ranges(ranges: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--range key=lo:hi`` (repeatable, comma-separated) → ``{key: (lo, hi)}`` in file units."""
    rg = {}
    for it in ranges or []:
        for part in split_list(it):
            k, _, v = part.partition("=")
            lo, _, hi = v.partition(":")
            try:
                rg[k.strip()] = (float(lo), float(hi))
            except ValueError:
                raise InputError(f"--range: expected key=lo:hi, got {part!r}") from None
    return rg


def _checked_before_start(sysobj, design, quantities: str | None, backend: str) -> tuple[str, ...]:
    """Validate what :func:`~toolkit.analysis.sweeps.run_sweep` would reject only later.

    Done before the progress bar is drawn and before ``run_sweep`` writes its
    checkpoint manifest, so that a typo is a one-line error that leaves no
    files behind. Returns the quantities in canonical order.
    """
    from toolkit.native.evaluate import BACKENDS, check_quantities

    design.validate(sysobj.box)
    qs = check_quantities(split_list(quantities) if quantities is not None else None, sysobj)
    if backend not in (*BACKENDS, "compiled-fast"):  # compiled-fast: former name of compiled, still accepted
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if sysobj.has_25d != (backend == "directional") and backend != "auto":
        raise InputError(f"--backend {backend}: a system {'with' if sysobj.has_25d else 'without'} 2.5-D cameras "
                         f"is swept by {'the directional backend (--backend auto or directional)' if sysobj.has_25d else 'auto, compiled, compiled-exact, casadi, numpy or loop'}")
    return qs


#: the quantities as the progress lines name them
_Q_SHORT = {"lambda_min_sym": "λ_min(sym M)", "min_real_eig": "min Re eig", "directional": "μ"}
#: seconds between two plain progress lines (stderr not a terminal)
PLAIN_EVERY_S = 10.0


def _progress_callback(show, semidefinite=frozenset()):
    """``progress(done, total, summary)`` of :func:`run_sweep` → ``show(done, total, rate, worst)``:
    points/s since the first call and the worst margin so far (in words), over the outputs that must be
    positive (``semidefinite``: the point-contact force sensors, 0 up to rounding by design, left out)."""
    t0 = time.perf_counter()
    first = {"n": None}

    def cb(done, total, summ):
        if first["n"] is None:
            first["n"] = done
        dt = time.perf_counter() - t0
        rate = (done - first["n"]) / dt if dt > 0 else 0.0
        worst = ""
        q = "lambda_min_sym" if "lambda_min_sym" in summ.quantities else summ.quantities[0]
        ks = [i for i, n in enumerate(summ.names) if n not in semidefinite] or list(range(len(summ.names)))
        if summ.n:
            k = int(min(ks, key=lambda i: summ.min[q][i]))
            worst = f"min {_Q_SHORT.get(q, q)} {summ.min[q][k]:.4g} ({summ.names[k]})"
        show(done, total, _rate(rate) if done > first["n"] else "", worst)

    return cb


def _rate(pps: float) -> str:
    """Points per second, one format for every sweep: ``794 points/s``, ``163 k points/s``, ``2.44 M points/s``."""
    return si(pps, "points/s")


def _plain_progress(err, total: int):
    """``show`` of :func:`_progress_callback` when stderr is not a terminal: a plain line every
    :data:`PLAIN_EVERY_S` seconds and at the end (a rich bar squeezed into a file is unreadable)."""
    last = {"t": None}

    def show(done, total_, rate, worst):
        now = time.perf_counter()
        if done < total and last["t"] is not None and now - last["t"] < PLAIN_EVERY_S:
            return
        if last["t"] is None and done == 0:     # the call before the first chunk: nothing to say yet
            last["t"] = now
            return
        last["t"] = now
        line = f"sweep {done}/{total} points ({100 * done / max(total, 1):.0f} %)" + (f", {rate}" if rate else "")
        if worst and len(line) + 2 + len(worst) <= err.width:
            line, worst = f"{line}; {worst}", ""
        print(line + (f"\n  {worst}" if worst else ""), file=sys.stderr, flush=True)

    return show


def _sweep_progress(err, total: int, hide: bool):
    """The rich progress display of a sweep on a terminal: a bar that fits the console's width, then a line
    with the rate and the worst margin so far (wrapped, never cut)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class _Progress(Progress):
        def get_renderables(self):
            yield self.make_tasks_table(self.tasks)
            for t in self.tasks:
                line = ", ".join(x for x in (t.fields.get("rate"), t.fields.get("worst")) if x)
                if line:
                    yield Text("  " + line, overflow="fold")

    fixed = 5 + 2 * len(str(total)) + 1 + 7 + 7 + 5       # "sweep", done/total, elapsed, remaining, gaps
    return _Progress(TextColumn("[bold]sweep"), BarColumn(bar_width=max(5, min(40, err.width - fixed - 1))),
                     MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(), console=err,
                     disable=hide, transient=False)


def _semidefinite_outputs(sysobj) -> frozenset:
    """The outputs semi-definite by design (point-contact force sensors, eq. 27), labelled so in the progress
    line and the table."""
    return frozenset(n for n in sysobj.output_names if sysobj.semidefinite_by_design(n))


def _run_with_progress(sysobj, design, output: Path, hide: bool, **kw):
    """:func:`run_sweep` under a progress display on stderr (``hide``: none): a rich bar on a terminal, plain
    lines otherwise."""
    from toolkit.analysis.sweeps import run_sweep

    err = console(stderr=True)
    # Ctrl-C is remembered and raised again at the next chunk: a KeyboardInterrupt that lands in a destructor
    # (numpy/zip/netCDF objects freed between chunks) is swallowed by Python, and the sweep would run on
    interrupted: list[int] = []

    def on_sigint(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, on_sigint) if main_thread else None
    plain = not hide and not err.is_terminal
    semi = _semidefinite_outputs(sysobj)
    with _sweep_progress(err, design.size, hide or plain) as prog:
        task = prog.add_task("sweep", total=design.size, rate="", worst="")
        if plain:
            shown = _progress_callback(_plain_progress(err, design.size), semi)
        else:
            shown = _progress_callback(lambda done, total, rate, worst: prog.update(task, completed=done, rate=rate,
                                                                                     worst=worst), semi)

        def cb(done, total, summ):
            if interrupted:
                raise KeyboardInterrupt
            shown(done, total, summ)

        try:
            return run_sweep(sysobj, design, output, progress=cb, **kw)
        except KeyboardInterrupt:
            err.print(f"interrupted: finished chunks are kept in {output}.parts/; continue with --resume")
            raise
        finally:
            if main_thread:
                signal.signal(signal.SIGINT, old)


#: longest ``at`` cell given as parameter values; longer ones are given as the point's index
AT_VALUES_MAX = 24


def _summary_table(summary: dict, varied: list[str], semidefinite: dict | None = None):
    """The sweep's table (80 columns) and the line that says what its ``at`` column holds.

    ``at``: the values of the varied parameters at the minimum, in the order the line names them, when
    they are short (a grid over a few parameters); else the point's index (its θ in ``--json``).
    ``every point``: the output does not vary over the sweep (min = max). ``semi exp.``: an output that is
    semi-definite by design (a point-contact force sensor, rank 1, eq. 27; ``semidefinite``: name → its floor,
    :func:`toolkit.present.robust_reports.required_margin`) and whose minimum is not below that floor: 0 up to
    rounding, so the share above the margin says nothing (as in ``taskfn report``). Below the floor it is
    indefinite somewhere: its share is shown like any other's.
    """
    semidefinite = semidefinite or {}
    from rich import box
    from rich.table import Table

    rows = [(name, q, s) for name, d in summary["outputs"].items() for q, s in d.items()]
    vals = {}
    for name, q, s in rows:
        loc = s.get("argmin") or {}
        vals[name, q] = ", ".join(f"{loc[k]:.4g}" for k in varied if k in loc)
    by_value = bool(varied) and all(len(v) <= AT_VALUES_MAX for v in vals.values())
    t = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    t.add_column("output", overflow="fold")
    t.add_column("quantity", no_wrap=True)
    t.add_column("min", justify="right", no_wrap=True)
    t.add_column(f"holds\n(≥ {summary['margin']:g})", justify="right", no_wrap=True)
    t.add_column("NaN", justify="right", no_wrap=True)
    t.add_column("at", no_wrap=True)
    constant = False
    labelled: set[str] = set()
    for name, q, s in rows:
        mn = "—" if s["min"] is None else f"{s['min']:.6g}"
        fr = "—" if s["fraction_holding"] is None else f"{100 * s['fraction_holding']:.2f} %"
        semi = name in semidefinite and s["min"] is not None and s["min"] >= semidefinite[name]
        if semi:
            fr = "semi exp."
            labelled.add(name)
        if s["min"] is not None and s.get("max") == s["min"]:
            at, constant = "every point", True
        elif by_value:
            at = vals[name, q] or "nominal"
        else:
            at = f"#{s['argmin_index']}"
        t.add_row(name, q, mn, fr, str(s["n_nan"]), at)
    if by_value:
        what = f"at: {', '.join(varied)} where the minimum is"
    else:
        what = "at: the index of the point of the minimum (its θ: 'argmin' in --json)"
    if constant:
        what += "\nevery point: the same value at every point of the sweep"
    if labelled:
        what += ("\nsemi exp.: " + ", ".join(sorted(labelled))
                 + " semi-definite by design (rank-1 point contact, eq. 27): its minimum is 0 up to rounding, "
                   "not a failure; taskfn certify proves it")
    return t, what


def _compiled_libraries() -> set:
    """The compiled margins libraries in the cache (to tell whether this run compiled one)."""
    try:
        from toolkit.native.codegen import cache_dir

        return set(cache_dir().glob("taskfn_margins_*.so"))
    except OSError:
        return set()


def _print_sweep(sysobj, design, res: dict, compiled: bool = False) -> None:
    """The table, what its ``at`` column holds and the run (``compiled``: this run compiled the backend)."""
    summary, run = res["summary"], res["run"]
    out = console()
    from toolkit.present.robust_reports import required_margin

    semi = {n: required_margin(sysobj, n, summary["margin"]) for n in _semidefinite_outputs(sysobj)}
    t, what = _summary_table(summary, list(design.varied(sysobj.box)), semi)
    out.print(f"{sysobj.name}: {summary['n_points']} points → {res['output']}", markup=False)
    out.print(t)
    out.print(what, markup=False)
    pps = run.get("points_per_second")
    out.print(f"backend {res['backend']}; chunks computed {run['chunks_computed']}, reused {run['chunks_reused']}; "
              f"{run['total_seconds']:.2f} s" + (f", {_rate(pps)}" if pps else ""))
    if compiled:
        out.print("(includes compiling the backend, done once: the next run reuses it)")
    if "map" in res:
        out.print(f"map: {res['map']['path']} ({res['map']['quantity']} of {res['map']['output']})")


# ---------------------------------------------------------------------------
# bench
# ---------------------------------------------------------------------------

def bench(
    system: Path | None = SYSTEM_ARG,
    points: int = typer.Option(1_000_000, "--points", min=1000, help="Points for the compiled backends."),
    repeats: int = typer.Option(9, "--repeats", min=1, help="Timings per backend (the median is reported; the compiled rows round-robin)."),
    threads: int = typer.Option(0, "--threads", min=0, help="Threads (0: all cores)."),
    isa: str = typer.Option("native", "--isa", help="Targets of the compiled rows, comma-separated: native, "
                            "x86-64-v2 (SSE4.2, 2 points/vector), x86-64-v3 (AVX2, 4), x86-64-v4 (AVX-512, 8); "
                            "or all alone (every level this CPU can execute). A level the CPU cannot execute is "
                            "skipped and said; the numpy and loop rows run once."),
    json_out: bool = typer.Option(False, "--json", help="Print the results as JSON."),
    output: Path | None = typer.Option(None, "-o", "--output", help="Also write the JSON to this file."),
) -> None:
    """Points/s of each backend vs a per-point and a batched numpy loop (same run, medians)."""
    from toolkit.analysis.sweeps.bench import benchmark
    from toolkit.native.codegen import ISAS

    isas = [x.strip() for x in isa.split(",") if x.strip()]
    bad = [x for x in isas if x not in (*ISAS, "all")]
    if bad or not isas or ("all" in isas and len(isas) > 1):
        raise InputError(f"--isa: expected a comma-separated list of {', '.join(ISAS)}, or 'all' alone, got {isa!r}")
    check_output_path(output)
    res = benchmark(load_system(system), n=points, repeats=repeats, threads=threads, isas=isas)
    for i, why in res["isas_skipped"].items():
        print(f"taskfn bench: skipped {i}: {why}", file=sys.stderr)
    if not emit_json(res, json_out, output, default=None):
        _print_bench(res)


#: short labels of the rows' ``what`` in the table (the JSON keeps the full names and each row's ``detail``)
_BENCH_WHAT = {"M + lambda_min_sym": "M + λmin", "margins, lane QR": "lane QR"}
_BENCH_LEGEND = ("M + λmin: M and λ_min(sym M) only; lane QR: margins by the former min Re eig; "
                 "of M only: margins ÷ M only (points/s)")
#: the bench table's columns (header, right-aligned, cell of a row), most important first; the last ones are
#: left out when the console is too narrow for them (a number is never cut)
_BENCH_COLUMNS = (
    ("backend", False, lambda r: r["backend"]),
    ("ISA (W)", False, lambda r: r.get("isa") or "" if not r.get("vector_width") else f"{r['isa']} ({r['vector_width']})"),
    ("what", False, lambda r: _BENCH_WHAT.get(r["what"], r["what"])),
    ("points/s", True, lambda r: si(r.get("points_per_second"))),
    ("× loop", True, lambda r: sig3(r.get("speedup_vs_loop"))),
    ("of M only", True, lambda r: f"{r['fraction_of_M_only']:.2f}" if "fraction_of_M_only" in r else ""),
    ("× numpy", True, lambda r: sig3(r.get("speedup_vs_numpy"))),
    ("per CPU-s", True, lambda r: si(r.get("points_per_cpu_second"))),
    ("points", True, lambda r: str(r["points"]) if "points" in r else "—"),
)
_BENCH_OPTIONAL = 4   # columns that may be left out: the last four (the JSON has them all)


def _bench_table(res: dict, columns):
    from rich import box
    from rich.table import Table

    t = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    for name, right, _ in columns:
        t.add_column(name, justify="right" if right else "left", no_wrap=True)
    for r in res["rows"]:
        if "error" in r:
            t.add_row(*[cell(r) if name in ("backend", "ISA (W)", "what") else "—" for name, _, cell in columns])
        else:
            t.add_row(*[cell(r) for _, _, cell in columns])
    return t


def _load_average(la) -> str:
    """``load average 0.79 1.09 1.41`` (1, 5, 15 min), or nothing where the platform has none."""
    return "" if not la else "load average " + " ".join(f"{x:.2f}" for x in la)


def _print_bench(res: dict, out=None) -> None:
    """The bench table at the console's width: the last columns of :data:`_BENCH_COLUMNS` left out if needed."""
    out = out or console()
    cols = list(_BENCH_COLUMNS)
    t = _bench_table(res, cols)
    while len(cols) > len(_BENCH_COLUMNS) - _BENCH_OPTIONAL and not fits(t, out.width):
        cols.pop()
        t = _bench_table(res, cols)
    la = _load_average(res.get("load_average"))
    out.print(f"{res['cpu_model']}, {res['cpu_count']} cores" + (f"; {la}" if la else "")
              + " (other jobs slow the wall clock)")
    out.print(f"{res['system']}: {res['n_params']} parameters, {len(res['outputs'])} outputs, "
              f"threads={res['threads']}, medians of {res['repeats']}")
    out.print(t)
    out.print(_BENCH_LEGEND)
    left = [name for name, _, _ in _BENCH_COLUMNS[len(cols):]]
    if left:
        out.print(f"not shown at {out.width} columns: {', '.join(left)} (in --json)")
    for r in res["rows"]:
        if "error" in r:
            out.print(f"{r['backend']} {r['what']} ({r.get('isa') or 'no ISA'}): {r['error']}", markup=False)


# ---------------------------------------------------------------------------
# plot
# ---------------------------------------------------------------------------

def plot(
    results: Path = typer.Argument(..., help="Sweep results (NetCDF) from `taskfn sweep --grid`."),
    output: Path = typer.Option(..., "-o", "--output", help="Map file (.png, .svg or .pdf)."),
    which: str | None = typer.Option(None, "--of", help="Subsystem or combination (default: the first combination)."),
    quantity: str | None = typer.Option(None, "--quantity", help="lambda_min_sym or min_real_eig (default: the first in the results; directional for 2.5-D)."),
    x: str | None = typer.Option(None, "--x", help="Parameter on the x axis (default: last grid dimension)."),
    y: str | None = typer.Option(None, "--y", help="Parameter on the y axis (default: the one before)."),
    at: list[str] | None = typer.Option(None, "--at", help="Values of the other grid parameters (grid dimensions "
                                        "other than --x, --y): key=value (nearest)."),
    margin: float | None = typer.Option(None, "--margin", callback=finite,
                                        help="Contour level (default: the sweep's margin; finite)."),
    json_out: bool = typer.Option(False, "--json", help="Print what was drawn as JSON."),
) -> None:
    """A 2-D slice of a margin over two parameters with its zero contour."""
    from toolkit.analysis.sweeps import open_results
    from toolkit.present.sweep_plots import plot_slice

    check_output_path(output)
    ds = open_results(results)
    sysname = which if which is not None else _default_plot_output(ds)
    info = plot_slice(ds, output, sysname, quantity, x, y, key_values(at, "--at"), margin)
    ds.close()
    if json_out:
        print(json.dumps(info, indent=2))
    else:
        console().print(f"{info['path']}: {info['quantity']} of M_{info['output']} over {info['x']} × {info['y']}, "
                        f"min {info['min']:.6g}, holds on {100 * info['fraction_holding']:.1f} % of the slice")


def _default_plot_output(ds) -> str:
    """The first combination recorded in the results, else the last output."""
    combos = json.loads(ds.attrs.get("combinations", "[]")) if "combinations" in ds.attrs else []
    return combos[0] if combos else [str(o) for o in ds["output"].values][-1]


def register(app: typer.Typer) -> None:
    """Add ``sweep``, ``bench`` and ``plot`` to ``app`` (in this order)."""
    app.command("sweep")(sweep)
    app.command("bench")(bench)
    app.command("plot")(plot)
