"""Sweeps of the calibration-error space: millions of margins per second, streamed, resumable.

Library API (used by the CLI ``taskfn sweep`` / ``bench`` / ``plot`` and by
the robustness and tuning analyses):

``evaluate_margins(system, thetas, backend="auto") -> {output: {"lambda_min_sym": (N,), "min_real_eig": (N,)}}``
    Margins of every subsystem and combination at many θ (file units).
``get_evaluator(system, backend, quantities, threads) -> Evaluator``
    The same as a reusable callable ``thetas → {quantity: (N, K)}``.
``grid_design(params, counts, fixed=None)`` / ``sample_design(n, method="sobol", seed=0)``
    Full-factorial grids and seeded quasi-random designs (scipy.stats.qmc).
``run_sweep(system, design, out="results.nc", ...) -> xarray.Dataset | None``
    Chunked evaluation with an on-the-fly summary, per-chunk checkpoints,
    ``resume=True``, and Dask (``workers=N`` or ``scheduler=ADDRESS``).
``summary_of(ds)``, ``open_results(path)``, ``plot_slice(ds, path, output, ...)``
``benchmark(system, n, repeats)``
    Points/s of every backend against a per-point and a batched numpy baseline.

Backends: ``compiled`` (generated C, 8 points per vector instruction,
eigenvalues in C, OpenMP), ``casadi`` (map + buffer), ``numpy`` (batched),
``loop`` (per-point baseline), ``auto``. See docs/sweeps.md.
"""

from toolkit.native.evaluate import (
    AGREE_TOL,
    BACKENDS,
    QUANTITIES,
    Evaluator,
    evaluate_margins,
    get_evaluator,
    numpy_model,
)

from .designs import SweepDesign, grid_design, sample_design
from .engine import (
    DEFAULT_CHUNK,
    DEFAULT_MARGIN,
    Summary,
    compute_chunk,
    evaluator_for,
    open_results,
    run_sweep,
    sample_points,
    summary_of,
)

__all__ = [
    "AGREE_TOL", "BACKENDS", "DEFAULT_CHUNK", "DEFAULT_MARGIN", "QUANTITIES", "Evaluator", "Summary", "SweepDesign",
    "compute_chunk", "evaluate_margins", "evaluator_for", "get_evaluator", "grid_design", "numpy_model",
    "open_results", "run_sweep", "sample_design", "sample_points", "summary_of",
]
