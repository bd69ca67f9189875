"""Margins at many calibration errors, behind one interface with several backends.

Per point θ and per output (every subsystem ``M_i``, eq. 15/17/26, and every
combination ``Σ κ_i M_i``, eq. 14) two numbers are computed:

* ``lambda_min_sym`` — λ_min((M + Mᵀ)/2); ``> 0`` is the paper's condition
  ``M > 0`` (eq. 13; eq. 17 for a camera, eq. 27 for the force sensor);
* ``min_real_eig`` — min Re eig(M); ``> 0`` is local exponential stability
  of ``ė = −λ M e`` (eq. 12).

Backends (``backend=``):

``compiled``
    C generated from the model, vectorised W points per instruction (W: one register of the target CPU), with
    the eigenvalue quantities in C, OpenMP threads (:mod:`toolkit.native.codegen`);
    the model in its better-conditioned, algebraically identical form
    (:func:`toolkit.native.codegen.residual_function`) with CSE and FMA.
``compiled-exact``
    The same C, but for ``system.function`` itself with exactly the CasADi
    virtual machine's arithmetic (``M`` bit for bit equal to the reference).
``casadi``
    The model's CasADi Function, ``map``-ped over blocks of points with
    CasADi threads and ``Function.buffer()`` (no copies), numpy eigenvalues.
``numpy``
    A batched numpy implementation: the same instruction walk
    (:mod:`toolkit.native.walker`) as numpy operations on arrays of points,
    numpy's batched ``eigvalsh`` / ``eigvals``.
``loop``
    The per-point numpy loop a user would write (``System.matrices`` with
    numpy, SVD pseudo-inverse): the baseline of the benchmark only.
``directional``
    A system with 2.5-D cameras (eq. 18): their task has no Jacobian at the
    goal under an intrinsic error, so the quantity is ``directional``, the
    margin ``μ = min over unit twists ξ of ξᵀ g(ξ)`` of
    :func:`toolkit.analysis.directional.directional_margins` (76 directions,
    the controller's homography pipeline in numpy; ``λ_min(sym M)`` sampled
    on the same directions for a 2-D camera or a force sensor). No
    generated C: ≈ 0.1 s per point for the 2.5-D example, one core per
    worker (``--workers N`` runs chunks in parallel). It lives in the analysis
    layer (:func:`toolkit.analysis.directional.directional_evaluator`, chosen by
    :func:`toolkit.analysis.sweeps.engine.evaluator_for`); here it is only named.
``auto``
    ``compiled`` when a C compiler is found, else ``casadi`` with a one-line
    notice on stderr; ``directional`` for a system with 2.5-D cameras.

All backends agree with ``System.evaluate`` + :mod:`toolkit.paper.positivity` to
:data:`AGREE_TOL` (tests/native/test_compiled_backend.py).
"""

from __future__ import annotations

import operator
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from toolkit.errors import CodegenError, InputError
from toolkit.native.walker import Const, Input, Op, Output, output_positions, walk
from toolkit.paper import positivity as conditions

QUANTITIES = ("lambda_min_sym", "min_real_eig")
#: the quantity of a system with 2.5-D cameras (the directional test, toolkit.analysis.directional)
QUANTITIES_25D = ("directional",)
BACKENDS = ("auto", "compiled", "compiled-exact", "casadi", "numpy", "loop", "directional")
#: former name of the ``compiled`` backend, still accepted
_ALIASES = {"compiled-fast": "compiled"}
#: agreement of every backend with the reference evaluation (absolute, on the default system)
AGREE_TOL = 1e-9
#: points per CasADi map / numpy block
BLOCK = 8192

@dataclass
class Evaluator:
    """A ready backend: ``evaluator(thetas) → {quantity: (N, K)}``.

    Attributes
    ----------
    backend : str
        Name of the backend actually used.
    names : list of str
        Output names (columns K), ``system.output_names`` order.
    quantities : tuple of str
    detail : str
        Human-readable description (compiler flags, threads…).
    """

    backend: str
    names: list[str]
    quantities: tuple[str, ...]
    fn: Callable = field(repr=False)
    detail: str = ""

    def __call__(self, thetas: np.ndarray) -> dict[str, np.ndarray]:
        return self.fn(np.ascontiguousarray(np.atleast_2d(np.asarray(thetas, float))))


def _eig_numpy(Ms: np.ndarray, quantities) -> dict[str, np.ndarray]:
    out = {}
    if "lambda_min_sym" in quantities:
        out["lambda_min_sym"] = conditions.lambda_min_sym(Ms)
    if "min_real_eig" in quantities:
        out["min_real_eig"] = conditions.min_real_eig(Ms)
    return out


def default_quantities(system=None) -> tuple[str, ...]:
    """:data:`QUANTITIES`, or :data:`QUANTITIES_25D` for a system with 2.5-D cameras."""
    return QUANTITIES_25D if system is not None and system.has_25d else QUANTITIES


def check_quantities(quantities: Sequence[str] | None, system=None) -> tuple[str, ...]:
    """The quantities in canonical order (``None``: :func:`default_quantities`); raise
    :class:`~toolkit.errors.InputError` on an unknown or empty list, or on one the system does not have
    (a system with 2.5-D cameras has ``directional`` only, a 2-D system not that one)."""
    allowed = default_quantities(system) if system is not None else QUANTITIES + QUANTITIES_25D
    if quantities is None:
        return allowed
    q = tuple(quantities)
    bad = [x for x in q if x not in allowed]
    if bad or not q:
        why = " (a system with 2.5-D cameras: the directional test)" if system is not None and system.has_25d else ""
        raise InputError(f"quantities must be among {', '.join(allowed)}{why}, got {list(q)}")
    return tuple(x for x in allowed if x in q)


# ---------------------------------------------------------------------------
# compiled
# ---------------------------------------------------------------------------

def _compiled(system, quantities, threads: int, variant: str = "fast", isa: str = "native") -> Evaluator | None:
    from toolkit.native import codegen

    lib = codegen.compile_variant(system, variant, isa=isa)
    if lib is None:
        return None
    want_lmin = "lambda_min_sym" in quantities
    want_minre = "min_real_eig" in quantities

    def fn(th):
        res = lib.evaluate(th, threads=threads, lambda_min=want_lmin, min_re=want_minre)
        lm, mr = res.lambda_min_sym, res.min_real_eig
        out = {}
        if want_lmin:
            out["lambda_min_sym"] = lm
        if want_minre and res.nbad:
            bad = ~np.isfinite(mr) & np.isfinite(lm if want_lmin else mr * 0)
            if bad.any():  # QR did not converge (never seen): recompute with LAPACK
                rows = np.nonzero(bad.any(axis=1))[0]
                Ms = lib.evaluate(th[rows], threads=threads, lambda_min=False, min_re=False, matrices=True).matrices
                mr[rows] = conditions.min_real_eig(Ms)
        if want_minre:
            out["min_real_eig"] = mr
        return out

    name = "compiled" if variant == "fast" else "compiled-exact"
    return Evaluator(name, list(system.output_names), quantities, fn,
                     f"generated C ({variant}, {isa}), {lib.lanes} points/vector, OpenMP threads={threads or 'all'}, "
                     f"{lib.path.name}")


# ---------------------------------------------------------------------------
# casadi map + buffer
# ---------------------------------------------------------------------------

def _casadi(system, quantities, threads: int) -> Evaluator:
    F = system.function
    K = F.n_out()
    m = BLOCK
    nthr = threads if threads > 0 else 2
    fmap = F.map(m, "thread", nthr)
    names = list(system.output_names)

    def fn(th):
        N = th.shape[0]
        res = {q: np.empty((N, K)) for q in quantities}
        buf, trigger = fmap.buffer()
        blk = np.zeros((m, th.shape[1]))
        outs = [np.zeros((m, 6, 6)) for _ in range(K)]
        buf.set_arg(0, memoryview(blk))
        for k in range(K):
            buf.set_res(k, memoryview(outs[k]))
        for s in range(0, N, m):
            n = min(m, N - s)
            blk[:n] = th[s:s + n]
            if n < m:
                blk[n:] = 0.0
            trigger()
            for k in range(K):
                # column-major 6×(6m): element (r, 6i+c) at outs[k][i, c, r]
                ev = _eig_numpy(np.swapaxes(outs[k][:n], 1, 2), quantities)
                for q in quantities:
                    res[q][s:s + n, k] = ev[q]
        return res

    return Evaluator("casadi", names, quantities, fn, f"CasADi map({m}, thread, {nthr}) + buffer, numpy eigen")


# ---------------------------------------------------------------------------
# batched numpy (the instruction list on arrays of points)
# ---------------------------------------------------------------------------

_NP_BIN = {"OP_ADD": operator.add, "OP_SUB": operator.sub, "OP_MUL": operator.mul, "OP_DIV": operator.truediv,
           "OP_POW": np.power, "OP_ATAN2": np.arctan2, "OP_FMIN": np.minimum, "OP_FMAX": np.maximum}
_NP_UN = {"OP_NEG": operator.neg, "OP_SQ": lambda a: a * a, "OP_INV": lambda a: 1.0 / a, "OP_SQRT": np.sqrt,
          "OP_SIN": np.sin, "OP_COS": np.cos, "OP_TAN": np.tan, "OP_EXP": np.exp, "OP_LOG": np.log,
          "OP_FABS": np.abs, "OP_ASIN": np.arcsin, "OP_ACOS": np.arccos, "OP_ATAN": np.arctan,
          "OP_TWICE": lambda a: 2.0 * a, "OP_ASSIGN": lambda a: a}


def _numpy_step(op: Op, rowcol: list) -> Callable[[list, np.ndarray, np.ndarray], None]:
    """One walked operation as ``step(w, th, out)`` on arrays of points."""
    if isinstance(op, Output):
        k, (r, c), src = op.res, rowcol[op.res][op.nz], op.src

        def step(w, th, out):
            out[:, k, r, c] = w[src]
    elif isinstance(op, Const):
        o, v = op.out, op.value

        def step(w, th, out):
            w[o] = np.full(th.shape[0], v)
    elif isinstance(op, Input):
        o, j = op.out, op.nz

        def step(w, th, out):
            w[o] = th[:, j]
    elif len(op.args) == 2 and op.op in _NP_BIN:
        o, f, (a, b) = op.out, _NP_BIN[op.op], op.args

        def step(w, th, out):
            w[o] = f(w[a], w[b])
    elif len(op.args) == 1 and op.op in _NP_UN:
        o, f, a = op.out, _NP_UN[op.op], op.args[0]

        def step(w, th, out):
            w[o] = f(w[a])
    else:
        raise CodegenError(f"operation {op.op} is not supported by the numpy backend")
    return step


def numpy_model(F: ca.Function) -> Callable[[np.ndarray], np.ndarray]:
    """Batched numpy evaluation of SX Function ``F`` (one input, 6×6 outputs).

    Returns ``f(thetas (N, dim)) → (N, K, 6, 6)``: every instruction of the
    CasADi algorithm (:func:`toolkit.native.walker.walk`) applied to arrays
    of ``N`` points, in order.
    """
    K = F.n_out()
    nw = F.sz_w()
    rowcol = output_positions(F)
    steps = [_numpy_step(op, rowcol) for op in walk(F)]

    def _model(th: np.ndarray) -> np.ndarray:
        out = np.zeros((th.shape[0], K, 6, 6))
        w: list = [None] * nw
        for step in steps:
            step(w, th, out)
        return out

    return _model


def _numpy(system, quantities) -> Evaluator:
    model = numpy_model(system.function)
    K = len(system.output_names)

    def fn(th):
        N = th.shape[0]
        res = {q: np.empty((N, K)) for q in quantities}
        for s in range(0, N, BLOCK):
            Ms = model(th[s:s + BLOCK])
            for k in range(K):
                ev = _eig_numpy(Ms[:, k], quantities)
                for q in quantities:
                    res[q][s:s + BLOCK, k] = ev[q]
        return res

    return Evaluator("numpy", list(system.output_names), quantities, fn, f"batched numpy, blocks of {BLOCK}")


def _loop(system, quantities) -> Evaluator:
    names = list(system.output_names)

    def fn(th):
        N = th.shape[0]
        res = {q: np.empty((N, len(names))) for q in quantities}
        for i in range(N):
            Ms = system.matrices(th[i])
            for k, n in enumerate(names):
                M = np.asarray(Ms[n], float)
                if "lambda_min_sym" in quantities:
                    res["lambda_min_sym"][i, k] = np.linalg.eigvalsh(0.5 * (M + M.T))[0]
                if "min_real_eig" in quantities:
                    res["min_real_eig"][i, k] = np.linalg.eigvals(M).real.min()
        return res

    return Evaluator("loop", names, quantities, fn, "per-point numpy loop (SVD pseudo-inverse)")


# ---------------------------------------------------------------------------
# the interface
# ---------------------------------------------------------------------------

def get_evaluator(system, backend: str = "auto", quantities: Sequence[str] | None = None, threads: int = 0,
                  notice: Callable[[str], None] | None = None, isa: str = "native") -> Evaluator:
    """Build the evaluator of ``backend`` for ``system``.

    Parameters
    ----------
    system : toolkit.paper.system.System
    backend : {"auto", "compiled", "compiled-exact", "casadi", "numpy", "loop", "directional"}
        ``compiled`` is the better-conditioned model
        (:func:`toolkit.native.codegen.residual_function`) with CSE, FMA and
        libmvec; ``compiled-exact`` reproduces the reference's ``M`` bit for
        bit (slower). ``compiled-fast`` is accepted as a former name of
        ``compiled``.
    quantities : sequence of {"lambda_min_sym", "min_real_eig"} or {"directional"}, optional
        Default :func:`default_quantities` (``directional`` for a system with 2.5-D cameras).
    threads : int
        Threads of the compiled / casadi backends (0: all cores).
    notice : callable, optional
        Receives the one-line notice when ``auto`` falls back (default: stderr).
    isa : str
        Target of the compiled backends: ``"native"`` (this CPU) or an x86-64
        level of :data:`toolkit.native.codegen.ISA_LEVELS` (benchmarks).
    """
    q = check_quantities(quantities, system)
    backend = _ALIASES.get(backend, backend)
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if system.has_25d or backend == "directional":
        raise InputError(f"backend {backend!r} for a system {'with' if system.has_25d else 'without'} 2.5-D cameras: "
                         "2.5-D cameras are evaluated by the directional backend only, which "
                         "toolkit.analysis.sweeps.evaluator_for chooses (no compiled one)")
    if backend in ("auto", "compiled", "compiled-exact"):
        ev = _compiled(system, q, threads, "exact" if backend == "compiled-exact" else "fast", isa)
        if ev is not None:
            return ev
        msg = "taskfn: no C compiler found; using the CasADi map backend (slower)"
        if backend != "auto":
            raise CodegenError("the compiled backend needs a C compiler (set $CC or install cc)")
        (notice or (lambda s: print(s, file=sys.stderr)))(msg)
        return _casadi(system, q, threads)
    if backend == "casadi":
        return _casadi(system, q, threads)
    if backend == "numpy":
        return _numpy(system, q)
    return _loop(system, q)


def evaluate_margins(system, thetas: np.ndarray, backend: str = "auto", quantities: Sequence[str] | None = None,
                     threads: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """λ_min(sym M) and min Re eig(M) of every output at many calibration errors.

    A system with 2.5-D cameras has neither (no Jacobian at the goal under an intrinsic error): this raises
    :class:`~toolkit.errors.InputError`; its directional margin is
    ``toolkit.analysis.sweeps.evaluator_for(system)(thetas)`` (or :func:`toolkit.analysis.sweeps.run_sweep`).

    Parameters
    ----------
    system : toolkit.paper.system.System
    thetas : (N, dim) array
        Calibration errors θ in file units, ordered like ``system.box.params``.
    backend : str
        See :func:`get_evaluator`.
    quantities : sequence of str, optional
        Subset of :data:`QUANTITIES` (default both).
    threads : int

    Returns
    -------
    dict output name → {quantity: (N,) array}
        Units: those of ``M`` (1 for cameras, s⁻¹ for a force sensor, mixed
        for a combination containing both; see docs/conventions.md).

    Examples
    --------
    >>> from toolkit.spec.system_file import load_system
    >>> s = load_system()
    >>> m = evaluate_margins(s, s.box.nominal()[None, :], backend="numpy")
    >>> round(float(m["cover"]["lambda_min_sym"][0]), 9)
    1.0
    """
    ev = get_evaluator(system, backend, quantities, threads)
    th = np.atleast_2d(np.asarray(thetas, float))
    if th.shape[1] != system.box.dim:
        raise InputError(f"thetas must be (N, {system.box.dim}), got {th.shape}")
    res = ev(th)
    return {n: {q: res[q][:, k] for q in ev.quantities} for k, n in enumerate(ev.names)}
