"""The sweep engine: chunks, on-the-fly summary, checkpoints, resume, Dask.

A sweep evaluates a :class:`SweepDesign` in chunks of ``chunk`` points.
Chunks are the unit of work everywhere: in-process, on a local Dask cluster
(``workers=N``) or on an existing one (``scheduler=ADDRESS``). Each finished
chunk is written atomically (temporary file + ``os.replace``) into the
checkpoint directory ``<out>.parts/`` together with its summary statistics;
``resume=True`` reads what is there, recomputes nothing already written and
computes only the missing chunks. When all chunks exist they are streamed
into one NetCDF file, written atomically, and the checkpoint
directory is removed (NetCDF-4 via ``netCDF4``). Memory stays at a few chunks whatever the size.

Summary, reduced chunk by chunk: for every output and quantity, the minimum,
its flat index and θ, the number of NaNs and the fraction of points where
the condition holds (``quantity ≥ margin``, the positivity rule; the paper's eq. 13 for
``lambda_min_sym``, stability of eq. 12 for ``min_real_eig``).

A process-level cache keeps one evaluator per (system hash, backend,
quantities, threads) so that Dask workers compile or load the library once.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from toolkit._version import __version__
from toolkit.errors import InputError
from toolkit.io import atomic_path, check_file_input, check_output_file, write_text_atomic
from toolkit.native.evaluate import check_quantities, get_evaluator
from toolkit.paper.positivity import DEFAULT_MARGIN as _DEFAULT_MARGIN
from toolkit.paper.positivity import check_margin

from .designs import SweepDesign

#: default points per chunk (θ of a chunk: 25 × 2¹⁷ × 8 B = 26 MB)
DEFAULT_CHUNK = 1 << 17
#: default points per chunk of a system with 2.5-D cameras (≈ 0.1 s per point: a checkpoint every few
#: seconds, and chunks for every worker)
DEFAULT_CHUNK_25D = 32
#: the positivity rule's default margin (a condition holds where quantity ≥ DEFAULT_MARGIN; a point
#: contact's semidefinite M_f has λ_min(sym) = 0 up to ~1e-13 of rounding, so it never "holds")
DEFAULT_MARGIN = _DEFAULT_MARGIN
MANIFEST = "manifest.json"
SCHEMA = "taskfn.sweep/1"

_EVALUATORS: dict[tuple, Any] = {}


# ---------------------------------------------------------------------------
# the spec shipped to every worker
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepSpec:
    """Everything a worker needs to compute one chunk (picklable, small)."""

    system_doc: dict
    system_source: str | None
    system_sha256: str | None
    design: dict
    chunk: int
    backend: str
    quantities: tuple[str, ...]
    threads: int
    margin: float

    @property
    def n_points(self) -> int:
        return SweepDesign.from_dict(self.design).size

    @property
    def n_chunks(self) -> int:
        return -(-self.n_points // self.chunk)

    def identity(self) -> dict:
        """What must match for a resume to be valid."""
        return {"schema": SCHEMA, "system_sha256": self.system_sha256, "design": self.design, "chunk": self.chunk,
                "quantities": list(self.quantities), "margin": self.margin}


def _system_of(spec: SweepSpec):
    from toolkit.spec.system_file import parse_system

    return parse_system(spec.system_doc, spec.system_source, spec.system_sha256)


def evaluator_for(system, backend: str = "auto", quantities=None, threads: int = 0):
    """:func:`toolkit.native.evaluate.get_evaluator`, or for a system with 2.5-D cameras the directional one
    (:func:`toolkit.analysis.directional.directional_evaluator`; ``backend`` auto or directional)."""
    if system.has_25d:
        check_quantities(quantities, system)
        if backend not in ("auto", "directional"):
            raise InputError(f"a system with 2.5-D cameras is swept by the directional backend (backend auto or "
                             f"directional), got backend {backend!r}")
        from toolkit.analysis.directional import directional_evaluator

        return directional_evaluator(system)
    return get_evaluator(system, backend, quantities, threads)


def _evaluator(spec: SweepSpec, system=None):
    key = (spec.system_sha256, json.dumps(spec.system_doc, sort_keys=True, default=str) if spec.system_sha256 is None else "",
           spec.backend, spec.quantities, spec.threads)
    ev = _EVALUATORS.get(key)
    if ev is None:
        system = system or _system_of(spec)
        ev = (evaluator_for(system, spec.backend, spec.quantities, spec.threads), system)
        _EVALUATORS[key] = ev
    return ev


# ---------------------------------------------------------------------------
# one chunk
# ---------------------------------------------------------------------------

def _chunk_stats(res: dict[str, np.ndarray], theta: np.ndarray, start: int, margin: float) -> dict:
    """Summary of one chunk: per quantity, per output column."""
    st: dict[str, Any] = {"start": int(start), "n": int(theta.shape[0]), "q": {}}
    for q, a in res.items():
        aT = np.ascontiguousarray(np.asarray(a).T)   # (K, N): reductions along contiguous rows
        finite = np.isfinite(aT)
        nan = aT.shape[1] - np.count_nonzero(finite, axis=1)
        if nan.any():
            lo_, hi_ = np.where(finite, aT, np.inf), np.where(finite, aT, -np.inf)
        else:
            lo_ = hi_ = aT
        imin = np.argmin(lo_, axis=1)
        amax = np.max(hi_, axis=1)
        st["q"][q] = {
            "min": [float(lo_[k, i]) for k, i in enumerate(imin)],
            "argmin": [int(start + i) for i in imin],
            "theta": [theta[i].tolist() for i in imin],
            "holds": [int(c) for c in np.count_nonzero(aT >= margin, axis=1)],
            "nan": [int(c) for c in nan],
            "max": [float(x) for x in amax],
        }
    return st


def compute_chunk(spec: SweepSpec, index: int, partdir: str | None, system=None) -> dict:
    """Evaluate chunk ``index``; write it to ``partdir`` (atomically) or return its arrays.

    Returns the chunk's statistics (and ``"arrays"`` when ``partdir`` is None).
    """
    ev, system = _evaluator(spec, system)
    design = SweepDesign.from_dict(spec.design)
    start = index * spec.chunk
    stop = min(start + spec.chunk, design.size)
    theta = design.points(system.box, start, stop)
    t0 = time.perf_counter()
    res = ev(theta)
    st = _chunk_stats(res, theta, start, spec.margin)
    st["index"] = int(index)
    st["backend"] = ev.backend
    st["seconds"] = time.perf_counter() - t0
    if partdir is None:
        st["arrays"] = res
        return st
    path = Path(partdir) / f"chunk_{index:07d}.npz"
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, stats=np.array(json.dumps(st)), **res)
    return st


def _read_part(partdir: Path, index: int) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(partdir / f"chunk_{index:07d}.npz") as z:
        st = json.loads(str(z["stats"]))
        arrays = {q: z[q] for q in z.files if q != "stats"}
    return st, arrays


def _read_stats(partdir: Path, index: int) -> dict:
    with np.load(partdir / f"chunk_{index:07d}.npz") as z:
        return json.loads(str(z["stats"]))


def _done_chunks(partdir: Path, n_chunks: int) -> list[int]:
    out = []
    for p in partdir.glob("chunk_*.npz"):
        try:
            i = int(p.stem.split("_")[1])
        except ValueError:
            continue
        if 0 <= i < n_chunks:
            out.append(i)
    return sorted(out)


# ---------------------------------------------------------------------------
# summary
# ---------------------------------------------------------------------------

class Summary:
    """On-the-fly reduction of chunk statistics.

    ``as_dict()`` → ``{"n_points", "margin", "outputs": {name: {quantity:
    {"min", "argmin_index", "argmin": {param: value}, "max",
    "fraction_holding", "n_nan"}}}}``; values in the units of ``M``.
    """

    def __init__(self, names: Sequence[str], quantities: Sequence[str], keys: Sequence[str], margin: float,
                 n_total: int):
        self.names = list(names)
        self.quantities = tuple(quantities)
        self.keys = list(keys)
        self.margin = float(margin)
        self.n_total = int(n_total)
        self.n = 0
        K = len(self.names)
        self.min = {q: np.full(K, np.inf) for q in self.quantities}
        self.max = {q: np.full(K, -np.inf) for q in self.quantities}
        self.arg = {q: np.full(K, -1, dtype=np.int64) for q in self.quantities}
        self.theta = {q: [None] * K for q in self.quantities}
        self.holds = {q: np.zeros(K, dtype=np.int64) for q in self.quantities}
        self.nan = {q: np.zeros(K, dtype=np.int64) for q in self.quantities}

    def add(self, st: Mapping) -> None:
        self.n += int(st["n"])
        for q in self.quantities:
            s = st["q"][q]
            for k in range(len(self.names)):
                v, a = s["min"][k], s["argmin"][k]
                # ties go to the smaller flat index: order-independent (Dask)
                if v < self.min[q][k] or (v == self.min[q][k] and (self.arg[q][k] < 0 or a < self.arg[q][k])):
                    self.min[q][k], self.arg[q][k], self.theta[q][k] = v, a, s["theta"][k]
                self.max[q][k] = max(self.max[q][k], s["max"][k])
                self.holds[q][k] += s["holds"][k]
                self.nan[q][k] += s["nan"][k]

    def as_dict(self) -> dict:
        out = {"n_points": self.n, "n_total": self.n_total, "margin": self.margin, "outputs": {}}
        for k, name in enumerate(self.names):
            d = {}
            for q in self.quantities:
                th = self.theta[q][k]
                d[q] = {
                    "min": float(self.min[q][k]) if np.isfinite(self.min[q][k]) else None,
                    "argmin_index": int(self.arg[q][k]),
                    "argmin": dict(zip(self.keys, th)) if th is not None else None,
                    "max": float(self.max[q][k]) if np.isfinite(self.max[q][k]) else None,
                    "fraction_holding": float(self.holds[q][k] / self.n) if self.n else None,
                    "n_nan": int(self.nan[q][k]),
                }
            out["outputs"][name] = d
        return out


# ---------------------------------------------------------------------------
# writing the result
# ---------------------------------------------------------------------------

def _flat_boxes(shape: tuple[int, ...], a: int, b: int):
    """Rectangular pieces ``(slices, offset, count)`` covering flat C-order range ``[a, b)``."""
    if a >= b:
        return
    if len(shape) == 1:
        yield (slice(a, b),), a, b - a
        return
    inner = int(np.prod(shape[1:]))
    i0, r0 = divmod(a, inner)
    i1, r1 = divmod(b, inner)
    if i0 == i1:
        for sl, off, n in _flat_boxes(shape[1:], r0, r1):
            yield (slice(i0, i0 + 1), *sl), i0 * inner + off, n
        return
    if r0:
        for sl, off, n in _flat_boxes(shape[1:], r0, inner):
            yield (slice(i0, i0 + 1), *sl), i0 * inner + off, n
        i0 += 1
    if i1 > i0:
        yield (slice(i0, i1), *(slice(0, s) for s in shape[1:])), i0 * inner, (i1 - i0) * inner
    if r1:
        for sl, off, n in _flat_boxes(shape[1:], 0, r1):
            yield (slice(i1, i1 + 1), *sl), i1 * inner + off, n


def _units(system) -> list[str]:
    u = {n: "1" for n in system.cameras}
    u.update({n: "s-1" for n in system.force_sensors})
    for c, w in system.combinations.items():
        kinds = {u[s] for s, k in w.items() if k != 0}
        u[c] = kinds.pop() if len(kinds) == 1 else "mixed (1 + s-1, see docs/conventions.md)"
    return [u[n] for n in system.output_names]


_QDOC = {
    "lambda_min_sym": "lambda_min((M + M^T)/2); >= margin: the paper's M > 0 (eq. 13, 17, 27)",
    "min_real_eig": "min Re eig(M); >= margin: exponential stability of de/dt = -lambda M e (eq. 12)",
    "directional": "min over 76 unit twists xi of xi^T g(xi), g the one-sided derivative of the estimated task "
                   "at the goal; >= margin: V = |x|^2/2 decreases near the goal (2.5-D cameras, eq. 18)",
}


def _attrs(system, spec: SweepSpec, summary: dict, backends: Sequence[str], run: dict) -> dict:
    return {
        "title": f"taskfn sweep of {system.name}",
        "schema": SCHEMA,
        "system_name": system.name,
        "system_source": str(system.source or ""),
        "system_sha256": str(system.source_sha256 or ""),
        "combinations": json.dumps(list(system.combinations)),
        "taskfn_version": __version__,
        "backend": ",".join(sorted(set(backends))),
        "design": json.dumps(spec.design, sort_keys=True),
        "design_kind": spec.design["kind"],
        "seed": int(spec.design.get("seed", 0)),
        "chunk": int(spec.chunk),
        "margin": float(spec.margin),
        "varied": json.dumps(list(SweepDesign.from_dict(spec.design).varied(system.box))),
        "summary": json.dumps(summary),
        "run": json.dumps(run),
        "box": json.dumps([{"sensor": q.sensor, "name": q.name, "lo": float(q.lo), "hi": float(q.hi), "unit": q.unit,
                            "description": q.description} for q in system.box.params]),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _layout(system, design: SweepDesign):
    """Dims, shape and coordinates of the result."""
    box = system.box
    if design.kind == "grid":
        dims = tuple(design.params)
        coords = {}
        for k, v in design.axes(box).items():
            p = box.params[box.index(k)]
            coords[k] = (k, v, {"units": p.unit, "long_name": p.description or k})
        return dims, design.shape, coords
    return ("sample",), (design.size,), {}


def _write_netcdf(out: Path, system, spec: SweepSpec, summary: dict, backends, run: dict,
                  source: Callable[[], Any], store_theta: bool = False) -> None:
    """Stream chunks ``source()`` → ``(start, theta, arrays)`` into NetCDF-4 ``out``, atomically."""
    import netCDF4

    design = SweepDesign.from_dict(spec.design)
    dims, shape, coords = _layout(system, design)
    names = list(system.output_names)
    K = len(names)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as f:
            for d, n in zip(dims, shape):
                f.createDimension(d, n)
            f.createDimension("output", K)
            v = f.createVariable("output", str, ("output",))
            v[:] = np.array(names, dtype=object)
            v = f.createVariable("output_units", str, ("output",))
            v[:] = np.array(_units(system), dtype=object)
            for k, (d, vals, at) in coords.items():
                v = f.createVariable(k, "f8", (d,))
                v[:] = vals
                v.setncatts(at)
            # θ of a sample sweep is regenerated from the design and the box (sample_points): stored on request
            sample_keys = list(design.varied(system.box)) if design.kind != "grid" and store_theta else []
            cvars = {}
            for k in sample_keys:
                p = system.box.params[system.box.index(k)]
                cvars[k] = f.createVariable(k, "f8", ("sample",), chunksizes=(min(design.size, 1 << 16),))
                # written once, in order: a small chunk cache (the default, 64 MB per
                # variable, would keep up to 64 MB of every coordinate in memory)
                cvars[k].set_var_chunk_cache(size=1 << 20, nelems=17, preemption=1.0)
                cvars[k].setncatts({"units": p.unit, "long_name": p.description or k})
            qvars = {}
            vchunks = [*(min(s_, c) for s_, c in zip(shape, _nc_chunks(shape))), K]
            for q in spec.quantities:
                qv = f.createVariable(q, "f8", (*dims, "output"), chunksizes=vchunks, fill_value=np.nan)
                qv.setncatts({"long_name": _QDOC[q], "units": "units of M (see output_units)",
                              "coordinates": " ".join(["output_units", *sample_keys])})
                qv.set_auto_mask(False)
                qv.set_var_chunk_cache(size=3 * 8 * K * int(np.prod(vchunks[:-1])), nelems=37, preemption=1.0)
                qvars[q] = qv
            bidx = [system.box.index(k) for k in sample_keys]
            for start, theta, arrays in source():
                n = next(iter(arrays.values())).shape[0]
                for sl, off, cnt in _flat_boxes(shape, start, start + n):
                    box_shape = tuple(x.stop - x.start for x in sl)
                    for q in spec.quantities:
                        qvars[q][(*sl, slice(0, K))] = arrays[q][off - start:off - start + cnt].reshape((*box_shape, K))
                for j, k in enumerate(sample_keys):
                    cvars[k][start:start + n] = theta[:, bidx[j]]
            fixed = dict(design.fixed)
            at = _attrs(system, spec, summary, backends, run)
            at["fixed"] = json.dumps({k: fixed.get(k, 0.0) for k in system.box.keys if k not in design.varied(system.box)})
            f.setncatts(at)


def _nc_chunks(shape):
    # about 2^18 points per HDF5 chunk, along the trailing dims first
    left = 1 << 18
    out = []
    for s in reversed(shape):
        c = max(1, min(s, left))
        out.append(c)
        left = max(1, left // c)
    return tuple(reversed(out))


def _in_memory(system, spec: SweepSpec, summary: dict, backends, run: dict, parts: dict[int, dict],
               store_theta: bool = False) -> xr.Dataset:
    design = SweepDesign.from_dict(spec.design)
    dims, shape, coords = _layout(system, design)
    names = list(system.output_names)
    data = {}
    order = sorted(parts)
    for q in spec.quantities:
        a = np.concatenate([parts[i]["arrays"][q] for i in order], axis=0) if order else np.empty((0, len(names)))
        data[q] = ((*dims, "output"), a.reshape((*shape, len(names))), {"long_name": _QDOC[q], "units": "units of M (see output_units)"})
    ds_coords = {"output": names, "output_units": ("output", _units(system))}
    for k, (d, vals, at) in coords.items():
        ds_coords[k] = (d, vals, at)
    if design.kind != "grid" and store_theta:
        th = design.points(system.box)
        for k in design.varied(system.box):
            p = system.box.params[system.box.index(k)]
            ds_coords[k] = ("sample", th[:, system.box.index(k)], {"units": p.unit, "long_name": p.description or k})
    ds = xr.Dataset(data, coords=ds_coords, attrs=_attrs(system, spec, summary, backends, run))
    fixed = dict(design.fixed)
    ds.attrs["fixed"] = json.dumps({k: fixed.get(k, 0.0) for k in system.box.keys if k not in design.varied(system.box)})
    return ds


# ---------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------

def _client(workers: int | None, scheduler: str | None, processes: bool):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=processes,
                           dashboard_address=None)
    return Client(cluster), cluster


def run_sweep(system, design: SweepDesign, out: str | Path | None = None, *, chunk: int | None = None,
              backend: str = "auto", quantities: Sequence[str] | None = None, margin: float = DEFAULT_MARGIN,
              threads: int = 0, workers: int | None = None, scheduler: str | None = None,
              processes: bool = True, resume: bool = False, overwrite: bool = False,
              progress: Callable[[int, int, Summary], None] | None = None,
              max_chunks: int | None = None, store_theta: bool = False) -> xr.Dataset | None:
    """Run a sweep; return its results as an xarray Dataset (``None`` if stopped by ``max_chunks``).

    Parameters
    ----------
    system : toolkit.paper.system.System
    design : SweepDesign
        See :func:`grid_design`, :func:`sample_design`.
    out : path, optional
        NetCDF file to write (checkpoints in ``<out>.parts/``). Without it the
        sweep runs in memory (no checkpoints) — for small sweeps only.
    chunk : int
        Points per chunk (default :data:`DEFAULT_CHUNK`, :data:`DEFAULT_CHUNK_25D` for a system with 2.5-D
        cameras); fixed for a sweep (a resume uses the one recorded).
    backend : str
        See :func:`toolkit.analysis.sweeps.get_evaluator`.
    quantities : sequence of str, optional
        ``lambda_min_sym`` (the paper's M > 0, eq. 13) and/or ``min_real_eig``
        (stability of eq. 12); default both. A system with 2.5-D cameras has ``directional`` only
        (``μ = min ξᵀ g(ξ)``, :mod:`toolkit.analysis.directional`), its default.
    margin : float
        A condition holds where ``quantity ≥ margin`` (units of ``M``; the positivity rule,
        default :data:`DEFAULT_MARGIN`).
    threads : int
        Threads per chunk (0: all cores in-process, 1 on a cluster).
    workers : int, optional
        Start a local Dask cluster of this many workers.
    scheduler : str, optional
        Address of an existing Dask scheduler (workers must see ``out``'s
        directory).
    processes : bool
        Local cluster with worker processes (False: threads in this process).
    resume : bool
        Continue an interrupted sweep: chunks already in ``<out>.parts/`` are
        kept, only the missing ones are computed.
    overwrite : bool
        Discard an existing ``out`` / checkpoint directory.
    progress : callable(done_points, total_points, summary), optional
        Called once before the first new chunk and after every chunk.
    max_chunks : int, optional
        Compute at most this many new chunks, then stop (leaving a resumable
        checkpoint; for tests and staged runs); needs ``out``.
    store_theta : bool
        Also write θ of every point of a sample sweep as coordinates of the ``sample`` dimension
        (25 doubles per point on the default system: 20 of the 28 GB of a 10⁸-point file). By default
        they are not stored: :func:`sample_points` regenerates them from the recorded design, seed and
        box, for any range of points.

    Returns
    -------
    xarray.Dataset or None
        Variables ``lambda_min_sym`` / ``min_real_eig`` with dims
        ``(*grid parameters, output)`` or ``(sample, output)`` (parameters as
        coordinates); attrs: provenance (``system_sha256``,
        ``taskfn_version``, ``backend``, ``seed``, ``design``) and
        ``summary`` (JSON, see :class:`Summary`) and ``run`` (JSON: chunks
        computed / reused, seconds, points/s). Opened lazily from ``out``
        when given (the caller closes it; ``resume=True`` on a finished
        ``out`` of the same sweep returns it, computing nothing), built in
        memory otherwise. ``None`` when ``max_chunks`` stopped the run before
        the last chunk (the checkpoints stay in ``<out>.parts/``).

    Raises
    ------
    toolkit.errors.InputError
        Bad arguments, an ``out`` that is a directory, an existing ``out`` or checkpoint directory without
        ``resume``/``overwrite``, or a resume of a different sweep.

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> from toolkit.analysis.sweeps import grid_design, summary_of
    >>> system = load_system()
    >>> ds = run_sweep(system, grid_design(["left.handeye_yaw_deg"], 11), backend="numpy")
    >>> float(ds["lambda_min_sym"].sel(output="left").min()) > 0.6
    True
    """
    t_start = time.perf_counter()
    design = design.validate(system.box)
    plan = _plan(system, design, out, chunk, backend, quantities, margin, threads, workers, scheduler, resume,
                 store_theta)
    done: list[int] = []
    if plan.out is not None:
        done, finished = _open_checkpoints(system, plan, resume, overwrite)
        if finished is not None:
            return finished
    tally = _Tally(Summary(list(system.output_names), plan.spec.quantities, system.box.keys, margin, design.size),
                   keep_arrays=plan.partdir is None, progress=progress)
    for i in done:
        tally.reuse(_read_stats(plan.partdir, i))
    todo = _todo(plan, done, max_chunks)
    tally.report()
    t_comp = time.perf_counter()
    _compute(system, plan, todo, tally, workers, scheduler, processes)
    t_done = time.perf_counter()
    if plan.partdir is not None and len(_done_chunks(plan.partdir, plan.spec.n_chunks)) < plan.spec.n_chunks:
        return None   # stopped by max_chunks: the checkpoints stay, to resume
    run = _run_record(plan, tally, len(done), len(todo), t_done - t_comp, workers, scheduler)
    return _finish(system, design, plan, tally, run, t_start)


@dataclass(frozen=True)
class _Plan:
    """What :func:`run_sweep` computes and where: the spec, the output file, the checkpoint directory."""

    spec: SweepSpec
    out: Path | None
    partdir: Path | None
    #: the checkpoint directory's manifest found on disk (before any ``overwrite``)
    manifest: dict | None
    #: write θ of every sample point as coordinates (else regenerated on demand: :func:`sample_points`)
    store_theta: bool = False


def _plan(system, design: SweepDesign, out, chunk, backend, quantities, margin, threads, workers, scheduler,
          resume, store_theta: bool = False) -> _Plan:
    """Check the arguments of :func:`run_sweep` and fix the sweep's spec (reads an existing manifest)."""
    quantities = check_quantities(quantities, system)
    margin = check_margin(margin)
    if workers is not None and scheduler is not None:
        raise InputError("give either workers or scheduler, not both")
    if workers is not None and int(workers) < 1:
        raise InputError(f"workers must be ≥ 1, got {workers}")
    N = design.size
    out = check_output_file(out) if out is not None else None
    partdir = Path(str(out) + ".parts") if out is not None else None
    if partdir is not None and partdir.exists() and not partdir.is_dir():
        raise InputError(f"{partdir}: is a file, expected the sweep's checkpoint directory")
    manifest = None
    if partdir is not None and (partdir / MANIFEST).exists():
        manifest = json.loads((partdir / MANIFEST).read_text())
    if chunk is None:
        default = DEFAULT_CHUNK_25D if system.has_25d else DEFAULT_CHUNK
        chunk = int(manifest["identity"]["chunk"]) if (manifest and resume) else min(default, max(N, 1))
    chunk = int(chunk)
    if chunk < 1:
        raise InputError(f"chunk must be ≥ 1, got {chunk}")
    cluster_threads = threads if threads else 1
    spec = SweepSpec(system.raw, system.source, system.source_sha256, design.to_dict(), chunk, backend, quantities,
                     cluster_threads if (workers or scheduler) else threads, float(margin))
    return _Plan(spec, out, partdir, manifest, bool(store_theta))


def _open_checkpoints(system, plan: _Plan, resume: bool, overwrite: bool) -> tuple[list[int], xr.Dataset | None]:
    """Resume bookkeeping of a sweep written to ``plan.out``.

    Returns ``(done, None)``: the chunks already in the checkpoint directory
    (none for a new sweep, whose directory and manifest it creates), or
    ``([], ds)``: the finished result when resuming a sweep already written.
    """
    out, partdir, spec, manifest = plan.out, plan.partdir, plan.spec, plan.manifest
    if overwrite:
        shutil.rmtree(partdir, ignore_errors=True)
        if out.exists():
            out.unlink()
        manifest = None
    if manifest is not None:
        if not resume:
            raise InputError(f"{partdir}: an interrupted sweep is there; pass --resume to continue it or --overwrite to start again")
        if manifest["identity"] != spec.identity():
            diff = [k for k in spec.identity() if manifest["identity"].get(k) != spec.identity()[k]]
            raise InputError(f"{partdir}: cannot resume, the sweep differs in: {', '.join(diff)}")
        return _done_chunks(partdir, spec.n_chunks), None
    if out.exists() and resume:
        return [], _finished_result(system, spec, out)
    if out.exists() and not overwrite:
        raise InputError(f"{out}: exists; pass --overwrite to replace it (or --resume to keep it)")
    partdir.mkdir(parents=True, exist_ok=True)
    _atomic_text(partdir / MANIFEST, json.dumps({"identity": spec.identity(), "system_source": system.source,
                                                  "taskfn_version": __version__}, indent=1))
    return [], None


def _finished_result(system, spec: SweepSpec, out: Path) -> xr.Dataset:
    """``out`` opened, if it holds the same sweep as ``spec`` (a resume then computes nothing)."""
    ds = open_results(out)
    same = (ds.attrs.get("system_sha256") == str(system.source_sha256 or "")
            and json.loads(ds.attrs.get("design", "{}")) == spec.design
            and all(q in ds.data_vars for q in spec.quantities) and float(ds.attrs.get("margin")) == spec.margin)
    if not same:
        ds.close()
        raise InputError(f"{out}: exists and holds a different sweep; pass --overwrite to replace it")
    return ds


@dataclass
class _Tally:
    """Bookkeeping of one run: the running :class:`Summary`, the back ends used, the chunks kept in memory."""

    summ: Summary
    keep_arrays: bool
    progress: Callable[[int, int, Summary], None] | None
    backends: list[str] = field(default_factory=list)
    parts: dict[int, dict] = field(default_factory=dict)
    computed_points: int = 0

    def reuse(self, st: Mapping) -> None:
        """Count a chunk found in the checkpoints (computed by an earlier run)."""
        self.summ.add(st)
        self.backends.append(st["backend"])

    def took(self, st: dict) -> None:
        """Count a chunk just computed (``st`` from :func:`compute_chunk`) and report progress."""
        self.reuse(st)
        self.computed_points += st["n"]
        if self.keep_arrays:
            self.parts[st["index"]] = st
        self.report()

    def report(self) -> None:
        """Call the progress callback with ``(points done, points in total, summary)``."""
        if self.progress:
            self.progress(self.summ.n, self.summ.n_total, self.summ)


def _todo(plan: _Plan, done: Sequence[int], max_chunks: int | None) -> list[int]:
    """Indices of the chunks to compute now: the missing ones, at most ``max_chunks``."""
    skip = set(done)
    todo = [i for i in range(plan.spec.n_chunks) if i not in skip]
    if max_chunks is not None:
        if plan.partdir is None:
            raise InputError("max_chunks needs an output file (checkpoints)")
        todo = todo[:int(max_chunks)]
    return todo


def _compute(system, plan: _Plan, todo: Sequence[int], tally: _Tally, workers: int | None, scheduler: str | None,
             processes: bool) -> None:
    """Compute chunks ``todo`` in this process or on Dask, each into ``tally``."""
    partdir = str(plan.partdir) if plan.partdir else None
    if workers is None and scheduler is None:
        _run_local(system, plan.spec, todo, partdir, tally)
    else:
        _run_dask(plan.spec, todo, partdir, tally, workers, scheduler, processes)


def _run_local(system, spec: SweepSpec, todo: Sequence[int], partdir: str | None, tally: _Tally) -> None:
    """The in-process chunk loop, in index order."""
    for i in todo:
        tally.took(compute_chunk(spec, i, partdir, system))


def _run_dask(spec: SweepSpec, todo: Sequence[int], partdir: str | None, tally: _Tally, workers: int | None,
              scheduler: str | None, processes: bool) -> None:
    """The Dask chunk loop: one task per chunk, counted as they complete; the client (and cluster) closed after."""
    from dask.distributed import as_completed

    client, cluster = _client(workers, scheduler, processes)
    try:
        futs = client.map(compute_chunk, [spec] * len(todo), list(todo), [partdir] * len(todo), pure=False)
        for fut in as_completed(futs):
            tally.took(fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_record(plan: _Plan, tally: _Tally, n_reused: int, n_computed: int, seconds: float, workers: int | None,
                scheduler: str | None) -> dict:
    """The ``run`` attribute (before ``total_seconds``): chunks reused / computed, compute time (s), points/s."""
    pts = tally.computed_points
    return {"chunks_total": plan.spec.n_chunks, "chunks_reused": n_reused, "chunks_computed": n_computed,
            "points_computed": pts, "compute_seconds": seconds,
            "points_per_second": pts / seconds if seconds > 0 and pts else None,
            "workers": workers, "scheduler": scheduler}


def _finish(system, design: SweepDesign, plan: _Plan, tally: _Tally, run: dict, t_start: float) -> xr.Dataset:
    """The result of a complete sweep: in memory, or streamed from the checkpoints into ``plan.out``.

    The NetCDF file is written atomically, then the checkpoint directory is removed.
    """
    summary = tally.summ.as_dict()
    run["total_seconds"] = time.perf_counter() - t_start
    if plan.out is None:
        return _in_memory(system, plan.spec, summary, tally.backends, run, tally.parts, plan.store_theta)
    _write_netcdf(plan.out, system, plan.spec, summary, tally.backends, run,
                  lambda: _checkpointed_chunks(system, design, plan), plan.store_theta)
    shutil.rmtree(plan.partdir, ignore_errors=True)
    return xr.open_dataset(plan.out, engine="netcdf4")


def _checkpointed_chunks(system, design: SweepDesign, plan: _Plan):
    """Chunks ``(start, theta, arrays)`` read back from the checkpoints, in order (θ: samples only)."""
    for i in range(plan.spec.n_chunks):
        st, arrays = _read_part(plan.partdir, i)
        theta = design.points(system.box, st["start"], st["start"] + st["n"]) if design.kind != "grid" else None
        yield st["start"], theta, arrays


def _atomic_text(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def summary_of(ds: xr.Dataset) -> dict:
    """The summary a sweep stored in its Dataset (see :class:`Summary`)."""
    try:
        return json.loads(ds.attrs["summary"])
    except KeyError:
        raise InputError("not a taskfn sweep result (no summary attribute)") from None


def sample_points(ds: xr.Dataset, start: int = 0, stop: int | None = None) -> np.ndarray:
    """θ (file units, ``(stop − start, dim)``, ordered like the box's parameters) of points ``start … stop−1``
    of a sweep's results, grid or samples.

    Read from the coordinates when the sweep stored them (``store_theta``), else regenerated from the
    recorded design (kind, seed, parameters, fixed values) and the box (``box`` attribute): the same
    numbers the sweep evaluated (scrambled Sobol, LHS and random are deterministic given the seed).
    """
    from toolkit.paper.calibration import ErrorBox, ErrorParam

    design = SweepDesign.from_dict(json.loads(ds.attrs["design"]))
    if "box" not in ds.attrs:
        raise InputError("these results record no error box (written before taskfn stored it); their θ are "
                         "the coordinates of the sample dimension")
    box = ErrorBox(tuple(ErrorParam(p["sensor"], p["name"], p["lo"], p["hi"], p["unit"], p["description"])
                         for p in json.loads(ds.attrs["box"])))
    stop = design.size if stop is None else min(int(stop), design.size)
    keys = list(design.varied(box))
    if design.kind != "grid" and keys and all(k in ds.coords or k in ds.variables for k in keys):
        out = np.tile(design.base(box), (stop - int(start), 1))
        for k in keys:
            out[:, box.index(k)] = np.asarray(ds[k].values[int(start):stop], float)
        return out
    return design.points(box, int(start), stop)


def open_results(path: str | Path) -> xr.Dataset:
    """Open a saved sweep (NetCDF) lazily; raise a :class:`~toolkit.errors.InputError` if it is not one."""
    p = check_file_input(path)
    if not p.exists():
        raise FileNotFoundError(2, "not found", str(p))
    try:
        ds = xr.open_dataset(p, engine="netcdf4")
    except Exception as exc:
        raise InputError(f"{p}: not a readable NetCDF file ({exc.__class__.__name__})") from None
    if ds.attrs.get("schema") != SCHEMA:
        raise InputError(f"{p}: not a taskfn sweep result")
    return ds
