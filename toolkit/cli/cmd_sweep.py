"""`taskfn sweep`, `taskfn bench`, `taskfn plot`: sweeps of the calibration-error space.

Thin: parse, call :mod:`toolkit.analysis.sweeps`, print with rich. Everything printed
is in the results (``summary`` attribute of the NetCDF file) or in the JSON
of ``--json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from toolkit.errors import TaskfnError


def _split(s: str | None) -> list[str]:
    return [x.strip() for x in (s or "").split(",") if x.strip()]


def _pairs(items: list[str] | None, what: str) -> dict[str, float]:
    out = {}
    for it in items or []:
        for part in _split(it):
            if "=" not in part:
                raise TaskfnError(f"{what}: expected key=value, got {part!r}")
            k, v = part.split("=", 1)
            try:
                out[k.strip()] = float(v)
            except ValueError:
                raise TaskfnError(f"{what}: {k.strip()}: not a number: {v!r}") from None
    return out


def _summary_table(summary: dict, title: str, varied: list[str]):
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    t.add_column("output", no_wrap=True)
    t.add_column("quantity", no_wrap=True, min_width=14)
    t.add_column("min", justify="right", no_wrap=True)
    t.add_column("at (varied parameters)")
    t.add_column(f"holds (> {summary['margin']:g})", justify="right")
    t.add_column("NaN", justify="right")
    for name, d in summary["outputs"].items():
        for q, s in d.items():
            loc = s.get("argmin") or {}
            short = ", ".join(f"{k}={loc[k]:.4g}" for k in varied if k in loc)
            mn = "—" if s["min"] is None else f"{s['min']:.6g}"
            fr = "—" if s["fraction_holding"] is None else f"{100 * s['fraction_holding']:.2f} %"
            if len(short) > 60:
                short = f"point #{s['argmin_index']} (see --json)"
            t.add_row(name, q, mn, short or "nominal", fr, str(s["n_nan"]))
    return t


def register(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep(
        system: Path | None = typer.Argument(None, help="System TOML file (default: the shipped paper set-up)."),
        params: str | None = typer.Option(None, "--params", help="Comma-separated parameters to vary (sensor.name); samples: default all."),
        grid: str | None = typer.Option(None, "--grid", help="Full-factorial grid: points per parameter, e.g. 200,200 (or one count for all)."),
        samples: int | None = typer.Option(None, "--samples", min=1, help="Number of quasi-random samples."),
        method: str = typer.Option("sobol", "--method", help="Sampler: sobol, lhs or random (scipy.stats.qmc)."),
        seed: int = typer.Option(0, "--seed", help="Sampler seed."),
        fix: list[str] | None = typer.Option(None, "--fix", help="Hold parameters at values: key=value[,key=value] (file units)."),
        ranges: list[str] | None = typer.Option(None, "--range", help="Grid range of a varied parameter instead of the box's: key=lo:hi (file units)."),
        output: Path = typer.Option(..., "-o", "--output", help="Results file (NetCDF); checkpoints in <file>.parts/."),
        chunk: int | None = typer.Option(None, "--chunk", min=1, help="Points per chunk (default 131072)."),
        backend: str = typer.Option("auto", "--backend", help="auto, compiled, compiled-exact, casadi, numpy or loop."),
        quantities: str = typer.Option("lambda_min_sym,min_real_eig", "--quantities", help="lambda_min_sym and/or min_real_eig."),
        margin: float = typer.Option(1e-9, "--margin", help="A condition holds where quantity > margin (units of M)."),
        threads: int = typer.Option(0, "--threads", min=0, help="Threads per chunk (0: all cores in-process, 1 per worker on a cluster)."),
        workers: int | None = typer.Option(None, "--workers", min=1, help="Start a local Dask cluster with N workers."),
        scheduler: str | None = typer.Option(None, "--scheduler", help="Address of an existing Dask scheduler."),
        resume: bool = typer.Option(False, "--resume", help="Continue an interrupted sweep from its checkpoints."),
        overwrite: bool = typer.Option(False, "--overwrite", help="Discard an existing result / checkpoints."),
        map_out: Path | None = typer.Option(None, "--map", help="Also write a map (PNG/SVG) of a 2-D grid slice."),
        map_output: str | None = typer.Option(None, "--map-output", help="Output shown by --map (default: the first combination)."),
        json_out: bool = typer.Option(False, "--json", help="Print the summary and run statistics as JSON."),
        quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
    ) -> None:
        """Evaluate λ_min(sym M) and min Re eig(M) of every subsystem and combination over a grid or samples."""
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        from toolkit.analysis.sweeps import grid_design, run_sweep, sample_design, summary_of
        from toolkit.present.sweep_plots import plot_slice
        from toolkit.spec.system_file import load_system

        if (grid is None) == (samples is None):
            raise TaskfnError("give exactly one of --grid COUNTS or --samples N")
        sysobj = load_system(system)
        keys = _split(params)
        fixed = _pairs(fix, "--fix")
        if grid is not None:
            if not keys:
                raise TaskfnError("--grid needs --params")
            try:
                counts = [int(c) for c in _split(grid)]
            except ValueError:
                raise TaskfnError(f"--grid: expected integers, got {grid!r}") from None
            if len(counts) == 1:
                counts = counts * len(keys)
            rg = {}
            for it in ranges or []:
                for part in _split(it):
                    k, _, v = part.partition("=")
                    lo, _, hi = v.partition(":")
                    try:
                        rg[k.strip()] = (float(lo), float(hi))
                    except ValueError:
                        raise TaskfnError(f"--range: expected key=lo:hi, got {part!r}") from None
            design = grid_design(keys, counts, fixed, rg)
        else:
            if ranges:
                raise TaskfnError("--range applies to --grid only")
            design = sample_design(samples, method, seed, keys, fixed)
        from toolkit.native.evaluate import BACKENDS, _check_quantities

        design.validate(sysobj.box)
        qs = _check_quantities(_split(quantities))
        if backend not in BACKENDS + ("compiled-fast",):
            raise TaskfnError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        console = Console(stderr=True)
        with Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("points"),
                      TextColumn("{task.fields[rate]}"), TextColumn("{task.fields[worst]}"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                      disable=quiet or json_out, transient=False) as prog:
            task = prog.add_task("sweep", total=design.size, rate="", worst="")
            import time as _t

            t0 = _t.perf_counter()
            first = {"n": None}

            def cb(done, total, summ):
                if first["n"] is None:
                    first["n"] = done
                dt = _t.perf_counter() - t0
                rate = (done - first["n"]) / dt if dt > 0 else 0.0
                worst = ""
                q = "lambda_min_sym" if "lambda_min_sym" in summ.quantities else summ.quantities[0]
                if summ.n:
                    k = int(min(range(len(summ.names)), key=lambda i: summ.min[q][i]))
                    worst = f"min {q} {summ.min[q][k]:.4g} ({summ.names[k]})"
                prog.update(task, completed=done, rate=f"{rate / 1e6:.2f} M/s", worst=worst)

            try:
                ds = run_sweep(sysobj, design, output, chunk=chunk, backend=backend, quantities=qs,
                               margin=margin, threads=threads, workers=workers, scheduler=scheduler, resume=resume,
                               overwrite=overwrite, progress=cb)
            except KeyboardInterrupt:
                console.print(f"interrupted: finished chunks are kept in {output}.parts/; continue with --resume")
                raise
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
        out = Console()
        out.print(_summary_table(summary, f"{sysobj.name}: {summary['n_points']} points → {output}",
                                 list(design.varied(sysobj.box))))
        pps = run.get("points_per_second")
        out.print(f"backend {res['backend']}; chunks computed {run['chunks_computed']}, reused {run['chunks_reused']}; "
                  f"{run['total_seconds']:.2f} s" + (f", {pps / 1e6:.3g} M points/s" if pps else ""))
        if "map" in res:
            out.print(f"map: {res['map']['path']} ({res['map']['quantity']} of {res['map']['output']})")

    @app.command("bench")
    def bench(
        system: Path | None = typer.Argument(None, help="System TOML file (default: the shipped paper set-up)."),
        points: int = typer.Option(1_000_000, "--points", min=1000, help="Points for the compiled backends."),
        repeats: int = typer.Option(9, "--repeats", min=1, help="Timings per backend (the median is reported; the compiled rows round-robin)."),
        threads: int = typer.Option(0, "--threads", min=0, help="Threads (0: all cores)."),
        json_out: bool = typer.Option(False, "--json", help="Print the results as JSON."),
        output: Path | None = typer.Option(None, "-o", "--output", help="Also write the JSON to this file."),
    ) -> None:
        """Points/s of each backend vs a per-point and a batched numpy loop (same run, medians)."""
        from rich.console import Console
        from rich.table import Table

        from toolkit.analysis.sweeps.bench import benchmark
        from toolkit.io import write_text_atomic
        from toolkit.spec.system_file import load_system

        res = benchmark(load_system(system), n=points, repeats=repeats, threads=threads)
        text = json.dumps(res, indent=2)
        if output is not None:
            write_text_atomic(output, text + "\n")
        if json_out:
            print(text)
            return
        t = Table(title=f"{res['system']}: {res['n_params']} parameters, {len(res['outputs'])} outputs, "
                        f"threads={res['threads']}, medians of {res['repeats']}", title_justify="left")
        for c in ("backend", "what", "points", "points/s", "points/CPU-s", "× loop", "× batched numpy"):
            t.add_column(c, justify="right" if c not in ("backend", "what") else "left")
        for r in res["rows"]:
            if "error" in r:
                t.add_row(r["backend"], r["what"], "—", r["error"], "", "", "")
                continue
            f = lambda x: "—" if x is None else f"{x:.3g}"
            t.add_row(r["backend"], r["what"], str(r["points"]), f"{r['points_per_second']:.3g}",
                      f(r.get("points_per_cpu_second")), f(r["speedup_vs_loop"]), f(r["speedup_vs_numpy"]))
        Console().print(f"load average {res['load_average']} on {res['cpu_count']} cores (a shared machine slows the wall clock)")
        Console().print(t)

    @app.command("plot")
    def plot(
        results: Path = typer.Argument(..., help="Sweep results (NetCDF) from `taskfn sweep --grid`."),
        output: Path = typer.Option(..., "-o", "--output", help="Map file (.png, .svg or .pdf)."),
        which: str | None = typer.Option(None, "--of", help="Subsystem or combination (default: the first combination)."),
        quantity: str = typer.Option("lambda_min_sym", "--quantity", help="lambda_min_sym or min_real_eig."),
        x: str | None = typer.Option(None, "--x", help="Parameter on the x axis (default: last grid dimension)."),
        y: str | None = typer.Option(None, "--y", help="Parameter on the y axis (default: the one before)."),
        at: list[str] | None = typer.Option(None, "--at", help="Values of the other grid parameters: key=value (nearest)."),
        margin: float | None = typer.Option(None, "--margin", help="Contour level (default: the sweep's margin)."),
        json_out: bool = typer.Option(False, "--json", help="Print what was drawn as JSON."),
    ) -> None:
        """A 2-D slice of a margin over two parameters with its zero contour."""
        from rich.console import Console

        from toolkit.analysis.sweeps import open_results
        from toolkit.present.sweep_plots import plot_slice

        ds = open_results(results)
        outs = [str(o) for o in ds["output"].values]
        sysname = which
        if sysname is None:
            combos = json.loads(ds.attrs.get("combinations", "[]")) if "combinations" in ds.attrs else []
            sysname = combos[0] if combos else outs[-1]
        info = plot_slice(ds, output, sysname, quantity, x, y, _pairs(at, "--at"), margin)
        ds.close()
        if json_out:
            print(json.dumps(info, indent=2))
        else:
            Console().print(f"{info['path']}: {info['quantity']} of M_{info['output']} over {info['x']} × {info['y']}, "
                            f"min {info['min']:.6g}, holds on {100 * info['fraction_holding']:.1f} % of the slice")
