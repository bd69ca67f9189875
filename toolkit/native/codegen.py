"""Compiled margins: C generated from the model, vectorised across points.

The model's named CasADi Function (``System.function``: θ → M_<name>…) is
translated, instruction by instruction (:mod:`toolkit.native.walker`), into
C in which every work variable is a vector of ``W`` points (GCC vector
extensions), so one instruction advances ``W`` calibration errors at once.
``W`` is chosen when the library is compiled, from the compiler's target
(``c/vec.h``): one register of that CPU, 8 doubles with AVX-512, 4 with
AVX/AVX2, 2 with SSE2 or NEON, 1 (scalar code) otherwise
(:attr:`CompiledMargins.lanes`). :data:`ISA_LEVELS` names the x86-64 levels
a library can be built for on one machine (``isa=``), for benchmarks that
compare them. Only that straight-line model and a
block of ``#define`` s (output counts and index tables) are generated; the
eigenvalue routines and the driver are C files shipped with the package
(``toolkit/native/c``, :data:`KERNEL_FILES`):

* ``lmin.c``: ``lambda_min_sym`` = λ_min((M + Mᵀ)/2) (eq. 13, 17, 27):
  Householder tridiagonalisation ``T``, then Laguerre's method on
  ``det(T − xI)`` from the Gershgorin lower bound (monotone and cubically
  convergent for a polynomial with real roots; Sturm bisection for a lane
  that does not converge);
* ``charpoly.c``: ``min_real_eig`` = min Re eig(M) (eq. 12): ``A = (M − L·I)/s``
  with ``L = λ_min(sym M)`` (every eigenvalue of ``M`` has real part ≥ ``L``,
  the field of values), its Hessenberg form and characteristic polynomial
  (Hessenberg recurrence), roots by Laguerre's method (started near the
  nearest root) with forward deflation, stopped as soon as a Routh–Hurwitz
  test certifies that no root lies left of the smallest real part found
  minus ``1e-12·s`` and some root lies left of it plus ``1e-12·s``.
  Lanes the test cannot certify (repeated or clustered eigenvalues, where
  polynomial roots are ill-conditioned) are computed by the Francis
  double-shift QR iteration (EISPACK ``hqr``) on ``M``, ``W`` lanes per vector
  (``qr_lanes.c``; one point at a time: ``qr_point.c``);
* an output whose ``M`` is rank 1 by construction (a force sensor with a
  point contact, eq. 25–26) takes the closed forms ``min Re eig =
  min(tr M, 0)`` and ``λ_min = (tr M − ‖M‖_F)/2`` (:func:`rank_one_outputs`);
* ``margins.c``: the driver (``taskfn_margins``, ``taskfn_eig``).

``evaluate(..., min_re_method="qr-lanes")`` computes min Re eig of every
output by the lane QR instead (the previous algorithm), a reference for
tests and benchmarks.

Two variants (:data:`VARIANTS`, :func:`compile_variant`): ``"fast"`` (the
``compiled`` backend) compiles :func:`residual_function`, an algebraically
identical, better-conditioned form of the model, with CSE, FMA and
fast-math in the model function; ``"exact"`` (``compiled-exact``) compiles
``system.function`` with exactly the CasADi virtual machine's arithmetic.

Blocks of ``W`` points are distributed over threads with OpenMP. The
library is compiled with the system C compiler (``$CC`` or ``cc``), and
cached on disk under ``$TASKFN_CACHE`` (default ``~/.cache/taskfn``) by the
SHA-256 of the C source (which contains the kernel files), the kernel
files, the compiler, the flags and the resolved target
(:func:`resolved_target`: ``-march=native`` expanded to the CPU's
features), so a second run does not recompile and a cache shared between
machines never loads a library built for another CPU.
:func:`compile_margins` returns ``None`` (with a one-line notice from the
caller) when no compiler is found.

Example
-------
>>> from toolkit.spec.system_file import load_system
>>> from toolkit.native.codegen import compile_margins
>>> lib = compile_margins(load_system())          # doctest: +SKIP
>>> res = lib.evaluate(thetas)                     # doctest: +SKIP
>>> res.lambda_min_sym, res.min_real_eig           # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import itertools
import os
import platform
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from toolkit.errors import CodegenError, InputError
from toolkit.native.walker import Apply, Const, Input, Op, Output, output_positions, walk

#: x86-64 micro-architecture levels a library can be built for (``-march=<level>``), each with the
#: CPU flags (``/proc/cpuinfo`` names) a machine needs to execute it, and the vector width ``W`` it gets
_V2 = ("cx16", "lahf_lm", "popcnt", "pni", "sse4_1", "sse4_2", "ssse3")
_V3 = (*_V2, "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave")
_V4 = (*_V3, "avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl")
ISA_LEVELS: dict[str, tuple[tuple[str, ...], int]] = {"x86-64-v2": (_V2, 2), "x86-64-v3": (_V3, 4), "x86-64-v4": (_V4, 8)}
#: every accepted ``isa``: the levels and ``native`` (the flags' own ``-march=native``)
ISAS = ("native", *ISA_LEVELS)
#: default compiler flags (no -ffast-math: results must agree with LAPACK to 1e-9)
DEFAULT_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off",
                 "-falign-functions=64", "-Wno-psabi")
#: (``-falign-functions=64``: the kernels' speed depended on their functions' address
#: modulo 64 without it, docs/sweeps.md "Eigenvalues in C")
#: flags of the ``fast`` variant: FMA contraction allowed (see :func:`compile_margins`)
FAST_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=fast",
              "-fno-trapping-math", "-fno-signed-zeros", "-falign-functions=64", "-Wno-psabi")
#: version of the generator (part of the cache key)
GENERATOR_VERSION = "24"
#: the C kernels (package data under ``toolkit/native/c``), in the order they are concatenated
KERNEL_FILES = ("vec.h", "qr_point.c", "lmin.c", "qr_lanes.c", "charpoly.c", "margins.c")
#: the line of ``margins.c`` replaced by the generated model function
MODEL_PLACEHOLDER = "@MODEL@"
#: methods of min Re eig: the characteristic polynomial (default), the lane QR, the one-point QR
MIN_RE_METHODS = ("charpoly", "qr-lanes", "qr-point")
#: bits of ``taskfn_margins``' argument ``what`` (``WANT_LMIN``… in ``c/margins.c``)
_WANT_LMIN, _WANT_MINRE, _MINRE_BITS = 1, 2, {"charpoly": 0, "qr-point": 4, "qr-lanes": 8}
#: modes of ``taskfn_eig`` (``EIG_QR_POINT``… in ``c/margins.c``)
_EIG_MODES = {"qr-point": 0, "qr-lanes": 1, "charpoly": 2}


def cache_dir() -> Path:
    """Directory of compiled libraries: ``$TASKFN_CACHE`` or ``~/.cache/taskfn``."""
    d = os.environ.get("TASKFN_CACHE")
    return Path(d) if d else Path.home() / ".cache" / "taskfn"


def find_compiler() -> str | None:
    """The system C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or ``None``."""
    for c in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if c and shutil.which(c):
            return shutil.which(c)
    return None


# ---------------------------------------------------------------------------
# the C kernels (package data)
# ---------------------------------------------------------------------------

def kernel_text(name: str) -> str:
    """The text of the kernel file ``name`` (one of :data:`KERNEL_FILES`)."""
    if name not in KERNEL_FILES:
        raise CodegenError(f"unknown kernel file {name!r} (expected one of {', '.join(KERNEL_FILES)})")
    try:
        return resources.files("toolkit.native").joinpath("c").joinpath(name).read_text(encoding="utf-8")
    except OSError as exc:
        raise CodegenError(f"kernel file c/{name} is missing from the installed package: {exc}") from exc


def kernel_sha256() -> str:
    """SHA-256 of every kernel file's name and content (part of the cache key)."""
    h = hashlib.sha256()
    for name in KERNEL_FILES:
        h.update(name.encode() + b"\0" + kernel_text(name).encode() + b"\0")
    return h.hexdigest()


def _kernels(model: str) -> str:
    """The kernel files concatenated, each after a ``#line`` marker (compiler
    messages name the file and line), with ``model`` in place of the
    placeholder line of ``margins.c``."""
    parts = []
    for name in KERNEL_FILES:
        text = kernel_text(name)
        if name == "margins.c":
            if text.count(MODEL_PLACEHOLDER + "\n") != 1:
                raise CodegenError(f"kernel file c/{name} must hold the line {MODEL_PLACEHOLDER} once")
            before, after = text.split(MODEL_PLACEHOLDER + "\n", 1)
            resume = before.count("\n") + 2
            text = f'{before}#line 1 "<generated model>"\n{model}\n#line {resume} "{name}"\n{after}'
        parts.append(f'#line 1 "{name}"\n{text}')
    return "".join(parts)


# ---------------------------------------------------------------------------
# the model: C emitter over the instruction walk
# ---------------------------------------------------------------------------

_C_BINOPS = {"OP_ADD": "+", "OP_SUB": "-", "OP_MUL": "*", "OP_DIV": "/"}
_C_UNOPS = {
    "OP_NEG": "-({a})", "OP_SQ": "({a})*({a})", "OP_INV": "1.0/({a})", "OP_SQRT": "vsqrt({a})",
    "OP_SIN": "vsin({a})", "OP_COS": "vcos({a})", "OP_TAN": "vtan({a})", "OP_EXP": "vexp({a})",
    "OP_LOG": "vlog({a})", "OP_FABS": "vfabs({a})", "OP_ASIN": "vasin({a})", "OP_ACOS": "vacos({a})",
    "OP_ATAN": "vatan({a})", "OP_TWICE": "2.0*({a})", "OP_ASSIGN": "({a})",
}
_C_BINFUN = {"OP_POW": "vpow({a},{b})", "OP_ATAN2": "vatan2({a},{b})", "OP_FMIN": "vmin({a},{b})", "OP_FMAX": "vmax({a},{b})"}


def _c_apply(op: Apply, const: dict[int, float], recip: bool) -> str:
    """The C statement of one unary or binary operation."""
    a = [f"w{i}" for i in op.args]
    if op.op in _C_BINOPS:
        b = op.args[1]
        if recip and op.op == "OP_DIV" and b in const and const[b] != 0.0 and np.isfinite(1.0 / const[b]):
            return f"    w{op.out} = {a[0]} * {1.0 / const[b]!r};"
        return f"    w{op.out} = {a[0]} {_C_BINOPS[op.op]} {a[1]};"
    if op.op in _C_UNOPS:
        return f"    w{op.out} = {_C_UNOPS[op.op].format(a=a[0])};"
    if op.op in _C_BINFUN:
        return f"    w{op.out} = {_C_BINFUN[op.op].format(a=a[0], b=a[1])};"
    raise CodegenError(f"operation {op.op} is not supported by the compiled backend")


def _c_statement(op: Op, rowcol: list, const: dict[int, float], recip: bool) -> str:
    """The C statement of one walked operation; ``const`` tracks the work
    variables that currently hold a constant (for ``recip``)."""
    if isinstance(op, Output):
        r, c = rowcol[op.res][op.nz]
        return f"    out[{op.res * 36 + r * 6 + c}] = w{op.src};"
    if isinstance(op, Const):
        const[op.out] = op.value
        return f"    w{op.out} = vbc({op.value!r});"
    line = f"    w{op.out} = in[{op.nz}];" if isinstance(op, Input) else _c_apply(op, const, recip)
    const.pop(op.out, None)
    return line


def emit_c_model(F: ca.Function, recip: bool = False) -> str:
    """C body computing every output of the SX Function ``F`` on lanes.

    Work variables are plain locals ``w<i>`` of type ``vd`` (W points);
    outputs are stored row-major into ``out[k*36 + i*6 + j]`` (zero first
    for an output that is not dense). ``recip``: divisions by a constant
    become multiplications by its reciprocal (≤ 1 ulp).
    """
    if not F.is_a("SXFunction"):
        raise CodegenError("compiled backend needs an SX Function")
    lines = [f"    vd {', '.join(f'w{i}' for i in range(F.sz_w()))};"]
    for k in range(F.n_out()):
        sp = F.sparsity_out(k)
        if sp.size() != (6, 6):
            raise CodegenError(f"output {F.name_out(k)} is {sp.size()}, expected 6×6")
        if sp.nnz() != 36:
            lines += [f"    out[{k * 36 + q}] = vbc(0.0);" for q in range(36)]
    rowcol = output_positions(F)
    const: dict[int, float] = {}
    lines += [_c_statement(op, rowcol, const, recip) for op in walk(F)]
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# the generated block and the whole source
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class OutputPlan:
    """How the driver treats each output (indices into the Function's outputs).

    Attributes
    ----------
    rank1 : tuple of int
        Rank 1 by construction (closed forms, :func:`rank_one_outputs`).
    general : tuple of int
        The others.
    plain : tuple of int
        General outputs whose λ_min starts from Gershgorin's bound.
    weyl : tuple of (int, ((int, float), ...))
        Combinations ``Σ κ_i M_i`` (κ_i ≥ 0, parts not combinations) whose
        λ_min starts from Weyl's bound ``Σ κ_i λ_min(sym M_i)`` (eq. 14).
    """

    rank1: tuple[int, ...]
    general: tuple[int, ...]
    plain: tuple[int, ...]
    weyl: tuple[tuple[int, tuple[tuple[int, float], ...]], ...]


def output_plan(K: int, rank1=(), combos=()) -> OutputPlan:
    """The :class:`OutputPlan` of ``K`` outputs (see :func:`generate_source`)."""
    r1 = sorted(set(int(k) for k in rank1))
    gen = [k for k in range(K) if k not in r1]
    # combinations among the general outputs whose parts are not combinations
    cmb = {int(k): tuple((int(i), float(w)) for i, w in parts) for k, parts in combos}
    gb = [(k, cmb[k]) for k in gen if k in cmb and all(i not in cmb and w >= 0 for i, w in cmb[k])]
    ga = [k for k in gen if k not in dict(gb)]
    return OutputPlan(tuple(r1), tuple(gen), tuple(ga), tuple(gb))


def _init(items, empty: str) -> str:
    """A C array initialiser ``{a, b, …}`` (``{empty}`` when there is none)."""
    return "{" + (", ".join(items) or empty) + "}"


def _defines(dim: int, K: int, plan: OutputPlan) -> str:
    """The generated ``#define`` block the kernel files are parametrised by."""
    gb = plan.weyl
    npart = max([len(p) for _, p in gb] or [1])
    d = {
        "CPK": f"{min(max(len(plan.general), 1), 8)}   /* matrices per min Re eig call (compile-time, for unrolling) */",
        "TASKFN_DIM": dim, "TASKFN_K": K, "TASKFN_NGEN": len(plan.general), "TASKFN_NR1": len(plan.rank1),
        "TASKFN_NGA": len(plan.plain), "TASKFN_NGB": len(gb), "TASKFN_NPART": npart,
        "TASKFN_R1": _init(map(str, plan.rank1), "0"),
        "TASKFN_GEN": _init(map(str, plan.general), "0"),
        "TASKFN_GA": _init(map(str, plan.plain), "0"),
        "TASKFN_GB": _init((str(k) for k, _ in gb), "0"),
        "TASKFN_ALLK": _init(map(str, range(K)), ""),
        "TASKFN_CBN": _init((str(len(p)) for _, p in gb), "0"),
        "TASKFN_CBP": _init((_init((str(i) for i, _ in p), "") for _, p in gb), "{0}"),
        "TASKFN_CBW": _init((_init((repr(float(w)) for _, w in p), "") for _, p in gb), "{0.0}"),
    }
    return "/* generated by toolkit.native.codegen */\n" + "".join(f"#define {k} {v}\n" for k, v in d.items())


def generate_source(F: ca.Function, recip: bool = False, model_fast_math: bool = False,
                    rank1: tuple[int, ...] = (), combos=()) -> str:
    """The complete C source of the margins library for Function ``F``.

    The generated ``#define`` block, then the kernel files
    (:data:`KERNEL_FILES`) with the model function in ``margins.c``.
    Exported symbol::

        int taskfn_margins(const double *theta, long n, double *lmin,
                           double *minre, double *Mout, int nthreads, int what)

    ``theta`` is ``(n, dim)`` row-major; ``lmin``/``minre`` are ``(n, K)``;
    ``Mout`` (may be NULL) is ``(n, K, 6, 6)``. Returns the number of points
    whose QR iteration did not converge (their ``minre`` is NaN).

    ``rank1``: outputs of rank 1 by construction (closed forms, see
    :func:`rank_one_outputs`); ``combos``: combinations ``Σ κ_i M_i`` (see
    :func:`combination_outputs`), whose λ_min starts from Weyl's bound
    ``Σ κ_i λ_min(sym M_i)``.

    ``model_fast_math``: compile the model function (never the eigenvalue
    routines, which rely on IEEE NaN/∞ semantics) with GCC's ``fast-math``
    (reassociation, reciprocals); only for a well-conditioned formula
    (:func:`residual_function`).
    """
    body = emit_c_model(F, recip)
    K = F.n_out()
    attr = '__attribute__((optimize("fast-math"))) ' if model_fast_math else ""
    model = f"static {attr}void model(const vd *in, vd *out)\n{{\n{body}\n}}"
    return _defines(F.nnz_in(0), K, output_plan(K, rank1, combos)) + _kernels(model)


# ---------------------------------------------------------------------------
# compile, cache, load
# ---------------------------------------------------------------------------

def _cc_version(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout.splitlines()[0]
    except Exception:  # pragma: no cover - exotic compilers
        return cc


def _try_compile(cc: str, src_path: Path, out_path: Path, flags: list[str]) -> str | None:
    """Compile; ``None`` on success, else the compiler's messages."""
    cmd = [cc, *flags, str(src_path), "-o", str(out_path), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return None if proc.returncode == 0 else proc.stderr


def _cpuinfo(keys: tuple[str, ...]) -> str | None:
    """The value of the first ``/proc/cpuinfo`` line whose key is one of ``keys``; ``None`` when there is none."""
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.split(":")[0].strip() in keys:
                return ln.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's name (``model name`` of ``/proc/cpuinfo``, else :func:`platform.processor`)."""
    return _cpuinfo(("model name", "Model", "cpu model")) or platform.processor() or platform.machine()


def cpu_flags() -> frozenset[str] | None:
    """The CPU's feature flags (``flags`` of ``/proc/cpuinfo``); ``None`` when unknown."""
    flags = _cpuinfo(("flags",))
    return None if flags is None else frozenset(flags.split())


def isa_support(isa: str) -> str | None:
    """``None`` if this machine can execute a library built for ``isa``, else why not (one line)."""
    if isa not in ISAS:
        raise InputError(f"isa must be one of {', '.join(ISAS)}, got {isa!r}")
    if isa == "native":
        return None
    if platform.machine() not in ("x86_64", "AMD64"):
        return f"{isa} is an x86-64 level; this machine is {platform.machine()}"
    have = cpu_flags()
    if have is None:
        return f"the CPU's features are unknown (no /proc/cpuinfo), so {isa} is not run"
    missing = [f for f in ISA_LEVELS[isa][0] if f not in have]
    return f"this CPU cannot execute {isa} (no {', '.join(missing)})" if missing else None


def executable_isas() -> tuple[str, ...]:
    """The levels of :data:`ISAS` this machine can execute (``native`` always)."""
    return tuple(i for i in ISAS if isa_support(i) is None)


def isa_flags(flags: tuple[str, ...], isa: str) -> tuple[str, ...]:
    """``flags`` with ``-march=native`` replaced by ``-march=<isa>`` (and ``-mtune=generic``) unless ``native``."""
    if isa not in ISAS:
        raise InputError(f"isa must be one of {', '.join(ISAS)}, got {isa!r}")
    if isa == "native":
        return tuple(flags)
    out = [f for f in flags if not f.startswith(("-march=", "-mtune="))]
    return (*out, f"-march={isa}", "-mtune=generic")


@functools.lru_cache(maxsize=16)
def resolved_target(cc: str, flags: tuple[str, ...]) -> str:
    """The target the compiler builds for with ``flags``: ``-march=native`` expanded.

    The machine options that the compiler's driver passes to its front end
    (``cc … -E -v -``), sorted and joined: gcc's ``-march=…``, ``-mtune=…``,
    every ``-m<feature>`` / ``-mno-<feature>``; clang's ``-target-cpu``,
    ``-tune-cpu`` and ``-target-feature`` pairs. The same ``-march=native`` gives a
    different string on a CPU with other features, so a library built for one
    CPU is never loaded on another from a shared cache. A compiler that
    cannot be asked gives ``unresolved:<machine>:<the flags>``.
    """
    mflags = [f for f in flags if f.startswith("-m")]
    try:
        proc = subprocess.run([cc, *mflags, "-E", "-v", "-", "-o", os.devnull], input="", capture_output=True,
                              text=True, timeout=30)
        lines = [ln for ln in proc.stderr.splitlines() if " -E " in ln and ("cc1" in ln or "clang" in ln)]
        toks = lines[-1].split() if lines else []
        opts = sorted({t for t in toks if t.startswith("-m")}              # gcc: -march=…, -m<feature>, -mno-…
                      | {f"{a} {b}" for a, b in itertools.pairwise(toks)      # clang -cc1: the CPU and its features
                         if a in ("-target-cpu", "-target-feature", "-tune-cpu")})
    except Exception:  # pragma: no cover - exotic compilers
        opts = []
    if not opts:
        return f"unresolved:{platform.machine()}:{' '.join(mflags)}"
    return " ".join(opts)


def library_key(src: str, cc_version: str, flags: tuple[str, ...], mvec: bool, target: str = "") -> str:
    """Cache key of a library: SHA-256 (24 hex digits) of the generator
    version, the kernel files, the source, the compiler, the flags and the
    resolved target (:func:`resolved_target`)."""
    parts = [GENERATOR_VERSION, kernel_sha256(), src, cc_version, " ".join(flags), f"mvec={mvec}", target]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


def _build(cc: str, src: str, flags: tuple[str, ...], mvec: bool, lib: Path) -> None:
    """Compile ``src`` into ``lib`` (atomically; with libmvec first if ``mvec``)."""
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        tmpd = Path(tmp)
        (tmpd / "m.c").write_text(src)
        out = tmpd / "m.so"
        err = _try_compile(cc, tmpd / "m.c", out, [*flags, "-DTASKFN_MVEC", "-lmvec"]) if mvec else ""
        if err is not None:
            err = _try_compile(cc, tmpd / "m.c", out, list(flags))
        if err is not None:
            raise CodegenError(f"compiling the margins library failed: {err.strip().splitlines()[-1] if err.strip() else 'no message'}")
        os.replace(out, lib)


@dataclass(frozen=True)
class MarginArrays:
    """Margins of many points from the compiled library.

    Attributes
    ----------
    lambda_min_sym : (N, K) array
        λ_min(sym M) per point and output (eq. 13); NaN where not asked for.
    min_real_eig : (N, K) array
        min Re eig(M) (eq. 12); NaN where not asked for or not converged.
    matrices : (N, K, 6, 6) array or None
        The matrices ``M``, when asked for.
    nbad : int
        Points with a NaN ``min Re eig`` (an eigenvalue iteration that did
        not converge, or a NaN in ``M``).
    """

    lambda_min_sym: np.ndarray
    min_real_eig: np.ndarray
    matrices: np.ndarray | None = None
    nbad: int = 0


def _what_bits(lambda_min: bool, min_re: bool, min_re_method: str) -> int:
    """The ``what`` argument of ``taskfn_margins`` for the named options."""
    if min_re_method not in _MINRE_BITS:
        raise InputError(f"min_re_method must be one of {', '.join(MIN_RE_METHODS)}, got {min_re_method!r}")
    return (_WANT_LMIN if lambda_min else 0) | (_WANT_MINRE if min_re else 0) | _MINRE_BITS[min_re_method]


@dataclass
class CompiledMargins:
    """A loaded margins library for one model (see :func:`compile_margins`).

    Attributes
    ----------
    path : Path
        The shared library.
    names : list of str
        Output names, in order (``system.output_names``).
    dim : int
        Length of θ.
    flags : tuple of str
    """

    path: Path
    names: list[str]
    dim: int
    flags: tuple[str, ...]

    @property
    def lanes(self) -> int:
        """Points per vector ``W`` the library was built with (``c/vec.h``: one register of its target)."""
        return int(self._lib.taskfn_lanes())

    def __post_init__(self):
        self._lib = ctypes.CDLL(str(self.path))
        f = self._lib.taskfn_margins
        f.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        f.argtypes = [dp, ctypes.c_long, dp, dp, dp, ctypes.c_int, ctypes.c_int]
        self._f = f
        g = self._lib.taskfn_eig
        g.restype = ctypes.c_int
        g.argtypes = [dp, ctypes.c_long, dp, dp, ctypes.c_int]
        self._g = g
        if self._lib.taskfn_dim() != self.dim or self._lib.taskfn_nout() != len(self.names):
            raise CodegenError(f"{self.path}: library does not match the model")

    def eig(self, Ms: np.ndarray, method: str = "qr-lanes") -> MarginArrays:
        """The compiled eigenvalue quantities of given matrices ``(N, 6, 6)``.

        Parameters
        ----------
        Ms : (N, 6, 6) array
        method : {"qr-lanes", "qr-point", "charpoly"}
            min Re eig by the lane (W points) QR, the one-point QR, or the
            characteristic-polynomial path of the sweeps.

        Returns
        -------
        MarginArrays
            ``(N,)`` arrays ``lambda_min_sym`` and ``min_real_eig``;
            ``nbad`` counts the NaN ``min_real_eig``.
        """
        if method not in _EIG_MODES:
            raise InputError(f"method must be one of {', '.join(MIN_RE_METHODS)}, got {method!r}")
        M = np.ascontiguousarray(np.asarray(Ms, float).reshape(-1, 6, 6))
        lmin = np.empty(M.shape[0])
        minre = np.empty(M.shape[0])
        dp = ctypes.POINTER(ctypes.c_double)
        self._g(M.ctypes.data_as(dp), M.shape[0], lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp), _EIG_MODES[method])
        return MarginArrays(lmin, minre, None, int(np.isnan(minre).sum()))

    def evaluate(self, thetas: np.ndarray, threads: int = 0, *, lambda_min: bool = True, min_re: bool = True,
                 min_re_method: str = "charpoly", matrices: bool = False) -> MarginArrays:
        """Margins at many points.

        Parameters
        ----------
        thetas : (N, dim) array, file units
        threads : int
            OpenMP threads (0: the OpenMP default, i.e. all cores).
        lambda_min : bool
            Compute λ_min(sym M) (eq. 13).
        min_re : bool
            Compute min Re eig(M) (eq. 12); the characteristic-polynomial
            path also computes λ_min.
        min_re_method : {"charpoly", "qr-lanes", "qr-point"}
            ``"qr-lanes"`` / ``"qr-point"``: the lane QR or the one-point QR
            instead of the characteristic polynomial (references for tests
            and benchmarks; rank-1 outputs then take the general path too).
        matrices : bool
            Also return the matrices ``(N, K, 6, 6)``.

        Returns
        -------
        MarginArrays
            ``(N, K)`` arrays (K = len(names)); the quantities not asked
            for are NaN.
        """
        what = _what_bits(lambda_min, min_re, min_re_method)
        th = np.ascontiguousarray(np.atleast_2d(thetas), dtype=float)
        if th.ndim != 2 or th.shape[1] != self.dim:
            raise InputError(f"thetas must be (N, {self.dim}), got {th.shape}")
        N = th.shape[0]
        K = len(self.names)
        lmin = np.empty((N, K))
        minre = np.empty((N, K))
        Ms = np.empty((N, K, 6, 6)) if matrices else None
        nbad = 0
        if N:
            dp = ctypes.POINTER(ctypes.c_double)
            nbad = self._f(th.ctypes.data_as(dp), N, lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp),
                           Ms.ctypes.data_as(dp) if matrices else None, int(threads), what)
        return MarginArrays(lmin, minre, Ms, int(nbad))


def compile_margins(system, flags: tuple[str, ...] | None = None, cache: Path | None = None,
                    cc: str | None = None, cse: bool = False, recip: bool = False,
                    mvec: bool = False, model: str = "reference", model_fast_math: bool = False) -> CompiledMargins | None:
    """Generate, compile (or reuse from the cache) and load the margins library.

    Parameters
    ----------
    system : toolkit.paper.system.System
    flags : tuple of str, optional
        Compiler flags (default :data:`DEFAULT_FLAGS`).
    cache : Path, optional
        Cache directory (default :func:`cache_dir`).
    cc : str, optional
        Compiler (default :func:`find_compiler`).
    cse, recip, mvec : bool
        Optional rewrites: common-subexpression elimination (``casadi.cse``),
        division by a constant as multiplication by its reciprocal, and
        libmvec's W-lane ``sin``/``cos``. The default (all off, and
        ``-ffp-contract=off``) performs exactly the arithmetic of the CasADi
        virtual machine, so ``M`` agrees with :meth:`System.evaluate` to the
        last bit. Any rewrite changes rounding; the model amplifies rounding
        about 10⁵-fold (its normal equations), measured on the default
        system: ``M`` then differs by ~7e-11 and min Re eig by up to ~4e-9
        (see ``docs/sweeps.md``).
    model : {"reference", "residual"}
        ``"reference"``: ``system.function`` itself; ``"residual"``: the
        algebraically identical, better-conditioned :func:`residual_function`.
    model_fast_math : bool
        Compile the model (not the eigenvalue code) with ``fast-math``.

    Returns
    -------
    CompiledMargins, or None when no C compiler is available.
    """
    cc = cc or find_compiler()
    if cc is None:
        return None
    flags = tuple(flags or DEFAULT_FLAGS)
    if model not in ("reference", "residual"):
        raise CodegenError(f"model must be 'reference' or 'residual', got {model!r}")
    F = system.function if model == "reference" else residual_function(system)
    F = cse_function(F) if cse else F
    src = generate_source(F, recip, model_fast_math, rank1=rank_one_outputs(system, F), combos=combination_outputs(system))
    d = Path(cache or cache_dir())
    d.mkdir(parents=True, exist_ok=True)
    lib = d / f"taskfn_margins_{library_key(src, _cc_version(cc), flags, mvec, resolved_target(cc, flags))}.so"
    if not lib.exists():
        _build(cc, src, flags, mvec, lib)
    return CompiledMargins(lib, list(system.output_names), system.box.dim, flags)


def combination_outputs(system) -> tuple:
    """``((k, ((i, κ_i), …)), …)``: output ``k`` is the combination ``Σ κ_i M_i``
    of outputs ``i`` (eq. 14), indices in ``system.output_names``."""
    names = list(system.output_names)
    return tuple((names.index(c), tuple((names.index(i), float(w)) for i, w in ws.items()))
                 for c, ws in system.combinations.items())


def rank_one_outputs(system, F: ca.Function | None = None, samples: int = 16) -> tuple[int, ...]:
    """Indices of the outputs whose ``M`` is rank 1 by construction.

    A force sensor with a single frictionless point contact has
    ``K = k n nᵀ`` (eq. 25), so ``M_f = Ŵ_f⁻¹ B⁻¹ K W_f`` (eq. 26) is
    ``u vᵀ``: its eigenvalues are ``tr M`` and five zeros, and the compiled
    code takes ``min Re eig = min(tr M, 0)`` in closed form. The structure is
    taken from the system (contact kind ``"point"``) and confirmed on
    ``samples`` points of the error box (σ₂ ≤ 1e-12 σ₁); an output that fails
    the check is treated as a general matrix.
    """
    F = F or system.function
    names = list(system.output_names)
    cand = [k for k, n in enumerate(names)
            if n in system.force_sensors and system.force_sensors[n].contact.kind == "point"]
    if not cand:
        return ()
    rng = np.random.default_rng(0)
    lo, hi = system.box.lo, system.box.hi
    th = lo + (hi - lo) * rng.random((samples, system.box.dim))
    keep = []
    for k in cand:
        ok = True
        for t in th:
            Mk = np.asarray(F(t)[k] if F.n_out() > 1 else F(t), float)
            sv = np.linalg.svd(Mk, compute_uv=False)
            if not (np.isfinite(sv).all() and sv[1] <= 1e-12 * sv[0]):
                ok = False
                break
        if ok:
            keep.append(k)
    return tuple(keep)


def cse_function(F: ca.Function) -> ca.Function:
    """``F`` with common subexpressions eliminated (``casadi.cse``), same I/O names."""
    x = ca.SX.sym(F.name_in(0), F.sparsity_in(0))
    outs = ca.cse(F.call([x]))
    return ca.Function(F.name() + "_cse", [x], outs, [F.name_in(0)], [F.name_out(k) for k in range(F.n_out())])


#: compiled variants: ``fast`` (the ``compiled`` backend) and ``exact`` (``compiled-exact``)
VARIANTS: dict[str, dict] = {
    "fast": {"model": "residual", "flags": FAST_FLAGS, "cse": True, "mvec": True, "model_fast_math": True},
    "exact": {"model": "reference", "flags": DEFAULT_FLAGS, "cse": False, "mvec": False},
}


def compile_variant(system, variant: str = "fast", cache: Path | None = None, cc: str | None = None,
                    isa: str = "native") -> CompiledMargins | None:
    """:func:`compile_margins` with the options of a named variant (:data:`VARIANTS`).

    ``"fast"``: :func:`residual_function` with CSE, FMA contraction
    (``-ffp-contract=fast``), libmvec ``sin``/``cos`` and GCC ``fast-math``
    in the model function (reassociation, reciprocals); its ``M`` is closer
    to an SVD-based evaluation than the reference's own (docs/sweeps.md).
    ``"exact"``: ``system.function`` with exactly the CasADi virtual
    machine's arithmetic (``M`` bit for bit equal to :meth:`System.evaluate`).
    ``isa``: ``"native"`` (this CPU) or an x86-64 level of :data:`ISA_LEVELS`
    (:func:`isa_flags`); a level this machine cannot execute raises
    :class:`~toolkit.errors.InputError` (:func:`isa_support`).
    """
    if variant not in VARIANTS:
        raise CodegenError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    why = isa_support(isa)
    if why is not None:
        raise InputError(f"compiled backend: {why}")
    opts = dict(VARIANTS[variant])
    opts["flags"] = isa_flags(opts["flags"], isa)
    return compile_margins(system, cache=cache, cc=cc, **opts)


def residual_function(system) -> ca.Function:
    """``system.function`` rewritten so that rounding is amplified less.

    For a camera (eq. 15/17) ``M = Ŵ⁻¹ L̂⁺ (D_A L) W``; with ``L̂`` of full
    column rank ``L̂⁺ L̂ = I``, so exactly

        ``M = Ŵ⁻¹ (I + L̂⁺ Δ) W``,  ``Δ = D_A L − L̂``,

    i.e. the normal equations ``(L̂ᵀL̂) X = L̂ᵀ Δ`` are solved for the small
    correction ``X = L̂⁺Δ`` (zero at θ = 0) instead of for ``L̂⁺ D_A L ≈ I``.
    The rounding of the normal equations, ``cond(L̂)²·ε`` relative to the
    solution, is then relative to ``‖X‖`` instead of ``‖I‖``, and ``Ŵ⁻¹`` is
    applied to ``I + X`` before ``W``. This is the ``residual`` form of
    :meth:`toolkit.paper.subsystem.CameraSubsystem.M` (the one definition of
    ``M``; the model is not restated here); force sensors (eq. 26) and
    combinations (eq. 14) are those of :meth:`System.matrices`. Same inputs,
    outputs and names as ``system.function``.
    """
    theta = ca.SX.sym("theta", system.box.dim)
    Ms = system.matrices(theta, form="residual")
    names = system.output_names
    outs = [ca.SX(Ms[n]) for n in names]
    return ca.Function("taskfn_M_residual", [theta], outs, ["theta"], [f"M_{n}" for n in names])
