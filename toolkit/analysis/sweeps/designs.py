"""Sweep designs: which calibration errors a sweep visits, chunk by chunk.

A :class:`SweepDesign` is a frozen description (kind, parameters, counts or
sample size, seed, values of the parameters held fixed) that can produce
any range ``[start, stop)`` of its points without producing the others, so
a sweep of 10⁸ points is generated chunk by chunk, on any worker, and a
resumed sweep regenerates exactly the same points.

* ``grid``: full factorial over 1-3 (or more) chosen parameters, the last
  varying fastest (like :meth:`ErrorBox.grid`), the others held at ``fixed``
  values (0 = nominal by default); a 1-point axis is the nominal value 0;
* ``sobol``: scrambled Sobol' points (``scipy.stats.qmc.Sobol``, seeded;
  a chunk is reached with ``fast_forward``);
* ``lhs``: Latin hypercube (``scipy.stats.qmc.LatinHypercube``, seeded);
  the stratification needs all ``n`` points at once, so ``n`` is limited to
  :data:`LHS_MAX` and the design is generated once per process;
* ``random``: uniform, from ``numpy`` generators seeded per block of
  :data:`RANDOM_BLOCK` points (independent of the chunk size).

All values are in file units (mm, deg, px, relative), like θ.
"""

from __future__ import annotations

import json
import threading
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import qmc

from toolkit.errors import InputError
from toolkit.paper.calibration import ErrorBox, check_seed

KINDS = ("grid", "sobol", "lhs", "random")
SAMPLE_KINDS = ("sobol", "lhs", "random")
#: largest Latin hypercube (it is generated whole: 25 parameters × 2·10⁶ × 8 B = 400 MB)
LHS_MAX = 2_000_000
#: points per independently seeded block of the ``random`` design
RANDOM_BLOCK = 4096


@dataclass(frozen=True)
class SweepDesign:
    """Which points of the calibration-error box a sweep evaluates.

    Parameters
    ----------
    kind : {"grid", "sobol", "lhs", "random"}
    params : tuple of str
        Parameter keys (``sensor.name``) that vary; for samples, empty means
        every parameter of the box.
    counts : tuple of int
        Grid only: points along each parameter (between its ``lo`` and ``hi``).
    n : int
        Samples only: number of points.
    seed : int
        Seed of the sampler (samples only; recorded in the results).
    fixed : tuple of (str, float)
        Values of the parameters that do not vary (others: 0, nominal).
    ranges : tuple of (str, float, float)
        Optional ``(key, lo, hi)`` overriding the box's range of a varied parameter.
    """

    kind: str
    params: tuple[str, ...] = ()
    counts: tuple[int, ...] = ()
    n: int = 0
    seed: int = 0
    fixed: tuple[tuple[str, float], ...] = ()
    ranges: tuple[tuple[str, float, float], ...] = ()

    # -- construction ----------------------------------------------------
    def validate(self, box: ErrorBox) -> SweepDesign:
        """Raise :class:`~toolkit.errors.InputError` unless the design fits ``box``; returns self."""
        if self.kind not in KINDS:
            raise InputError(f"design kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        self._check_params(box)
        self._check_size()
        return self

    def _check_params(self, box: ErrorBox) -> None:
        """Varied, fixed and ranged parameters exist in ``box``, once each, ranges finite."""
        for k in self.params:
            box.index(k)
        for k, _ in self.fixed:
            box.index(k)
            if k in self.params:
                raise InputError(f"parameter {k!r} is both varied and fixed")
        for k, lo, hi in self.ranges:
            if k not in self.varied(box):
                raise InputError(f"range given for {k!r}, which does not vary")
            if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
                raise InputError(f"range of {k!r} must be finite with lo ≤ hi, got [{lo}, {hi}]")
        if len(set(self.params)) != len(self.params):
            raise InputError(f"parameters repeat: {list(self.params)}")

    def _check_size(self) -> None:
        """Grid counts match the parameters and are ≥ 1; a sample size is ≥ 1 (≤ :data:`LHS_MAX` for lhs)."""
        if self.kind == "grid":
            if not self.params:
                raise InputError("a grid needs at least one parameter")
            if len(self.counts) != len(self.params):
                raise InputError(f"grid: {len(self.params)} parameters but {len(self.counts)} counts")
            if any(int(c) < 1 for c in self.counts):
                raise InputError(f"grid counts must be ≥ 1, got {list(self.counts)}")
        else:
            if self.n < 1:
                raise InputError(f"number of samples must be ≥ 1, got {self.n}")
            check_seed(self.seed)
            if self.kind == "lhs" and self.n > LHS_MAX:
                raise InputError(f"a Latin hypercube is generated whole; n ≤ {LHS_MAX} (got {self.n}); use sobol")

    def varied(self, box: ErrorBox) -> tuple[str, ...]:
        """Keys of the varied parameters (all of the box for samples without ``params``)."""
        if self.kind != "grid" and not self.params:
            return tuple(box.keys)
        return tuple(self.params)

    @property
    def size(self) -> int:
        """Number of points."""
        if self.kind == "grid":
            return int(np.prod([int(c) for c in self.counts]))
        return int(self.n)

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape ``counts`` (samples: ``(n,)``)."""
        return tuple(int(c) for c in self.counts) if self.kind == "grid" else (int(self.n),)

    def bounds(self, box: ErrorBox) -> tuple[np.ndarray, np.ndarray]:
        """``lo, hi`` of the varied parameters (file units)."""
        keys = self.varied(box)
        over = {k: (lo, hi) for k, lo, hi in self.ranges}
        lo = np.array([over.get(k, (box.params[box.index(k)].lo,))[0] for k in keys], float)
        hi = np.array([over[k][1] if k in over else box.params[box.index(k)].hi for k in keys], float)
        return lo, hi

    def axes(self, box: ErrorBox) -> dict[str, np.ndarray]:
        """Grid only: coordinate values along each varied parameter (file units).

        ``c ≥ 2`` points are spread evenly from ``lo`` to ``hi``; a 1-point
        axis is the parameter's nominal value 0 (the midpoint of a range
        that excludes 0), not the corner ``lo``.
        """
        if self.kind != "grid":
            raise InputError("axes are defined for grid designs only")
        lo, hi = self.bounds(box)
        out = {}
        for i, (k, c) in enumerate(zip(self.params, self.counts)):
            if int(c) == 1:
                out[k] = np.array([0.0 if lo[i] <= 0.0 <= hi[i] else 0.5 * (lo[i] + hi[i])])
            else:
                out[k] = np.linspace(lo[i], hi[i], int(c))
        return out

    def base(self, box: ErrorBox) -> np.ndarray:
        """θ of the parameters that do not vary (0 or their ``fixed`` value)."""
        th = box.nominal()
        for k, v in self.fixed:
            th[box.index(k)] = v
        return th

    # -- points -----------------------------------------------------------
    def points(self, box: ErrorBox, start: int = 0, stop: int | None = None) -> np.ndarray:
        """θ of points ``start … stop-1``, an array ``(stop-start, box.dim)``."""
        N = self.size
        stop = N if stop is None else min(int(stop), N)
        start = int(start)
        if not 0 <= start <= stop:
            raise InputError(f"point range [{start}, {stop}) outside [0, {N})")
        m = stop - start
        keys = self.varied(box)
        idx = [box.index(k) for k in keys]
        full = self.kind != "grid" and idx == list(range(box.dim))
        out = np.empty((m, box.dim)) if full else np.tile(self.base(box), (m, 1))
        lo, hi = self.bounds(box)
        if m == 0:
            return out
        if self.kind == "grid":
            sub = np.unravel_index(np.arange(start, stop), self.shape)
            ax = self.axes(box)
            for j, k in enumerate(keys):
                out[:, idx[j]] = ax[k][sub[j]]
            return out
        d = len(keys)
        if self.kind == "sobol":
            u = _sobol(d, self.seed, start, m)
        elif self.kind == "lhs":
            u = _lhs(d, self.n, self.seed)[start:stop]
        else:
            u = np.empty((m, d))
            b0, b1 = start // RANDOM_BLOCK, (stop - 1) // RANDOM_BLOCK
            for b in range(b0, b1 + 1):
                blk = np.random.default_rng([self.seed, b]).random((RANDOM_BLOCK, d))
                lo_i, hi_i = max(start, b * RANDOM_BLOCK), min(stop, (b + 1) * RANDOM_BLOCK)
                u[lo_i - start:hi_i - start] = blk[lo_i - b * RANDOM_BLOCK:hi_i - b * RANDOM_BLOCK]
        if idx == list(range(out.shape[1])):   # every parameter varied, in order: no scatter
            return lo + u * (hi - lo)
        out[:, idx] = lo + u * (hi - lo)
        return out

    # -- (de)serialisation --------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "kind": self.kind, "params": list(self.params), "counts": [int(c) for c in self.counts],
            "n": int(self.n), "seed": int(self.seed), "fixed": [[k, float(v)] for k, v in self.fixed],
            "ranges": [[k, float(lo), float(hi)] for k, lo, hi in self.ranges],
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> SweepDesign:
        return cls(
            kind=d["kind"], params=tuple(d.get("params", ())), counts=tuple(int(c) for c in d.get("counts", ())),
            n=int(d.get("n", 0)), seed=int(d.get("seed", 0)),
            fixed=tuple((k, float(v)) for k, v in d.get("fixed", ())),
            ranges=tuple((k, float(lo), float(hi)) for k, lo, hi in d.get("ranges", ())),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


_SOBOL = threading.local()


def _sobol(d: int, seed: int, start: int, m: int) -> np.ndarray:
    """Points ``start … start+m-1`` of the scrambled Sobol' sequence (d, seed).

    ``fast_forward`` costs O(start); a per-thread engine is kept where the
    previous chunk ended, so consecutive chunks only skip the difference.
    """
    cache = getattr(_SOBOL, "engines", None)
    if cache is None:
        cache = _SOBOL.engines = {}
    eng, pos = cache.get((d, seed), (None, 0))
    if eng is None or pos > start:
        eng, pos = qmc.Sobol(d=d, scramble=True, seed=seed), 0
    if start > pos:
        eng.fast_forward(start - pos)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # balance warning for n not a power of 2
        u = eng.random(m)
    cache[(d, seed)] = (eng, start + m)
    return u


@lru_cache(maxsize=2)
def _lhs(d: int, n: int, seed: int) -> np.ndarray:
    u = qmc.LatinHypercube(d=d, seed=seed).random(n)
    u.setflags(write=False)
    return u


def grid_design(params: Sequence[str], counts: Sequence[int] | int, fixed: Mapping[str, float] | None = None,
                ranges: Mapping[str, tuple[float, float]] | None = None) -> SweepDesign:
    """Full-factorial grid over ``params`` (``counts`` per parameter, or one count for all).

    Examples
    --------
    >>> d = grid_design(["left.fx_scale", "left.u0_px"], [5, 3])
    >>> d.kind, d.counts
    ('grid', (5, 3))
    """
    params = tuple(params)
    if isinstance(counts, (int, np.integer)):
        counts = (int(counts),) * len(params)
    return SweepDesign("grid", params, tuple(int(c) for c in counts), fixed=tuple((fixed or {}).items()),
                       ranges=tuple((k, float(a), float(b)) for k, (a, b) in (ranges or {}).items()))


def sample_design(n: int, method: str = "sobol", seed: int = 0, params: Sequence[str] = (),
                  fixed: Mapping[str, float] | None = None) -> SweepDesign:
    """``n`` quasi-random (``sobol``, ``lhs``) or random points over ``params`` (default all).

    Examples
    --------
    >>> d = sample_design(1024, seed=1)
    >>> d.kind, d.n
    ('sobol', 1024)
    """
    if method not in SAMPLE_KINDS:
        raise InputError(f"sampling method must be one of {', '.join(SAMPLE_KINDS)}, got {method!r}")
    return SweepDesign(method, tuple(params), (), int(n), int(seed), tuple((fixed or {}).items()))
