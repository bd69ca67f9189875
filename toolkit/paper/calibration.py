"""Calibration-error spaces: named parameters with ranges, grids and samplers.

An :class:`ErrorBox` is an ordered list of :class:`ErrorParam`; a point of
the box is a vector ``θ`` in *file units* (mm, deg, px, relative), ordered
like :attr:`ErrorBox.params`. ``θ = 0`` is the nominal point (estimate =
truth). Samplers are seeded and reproducible (``scipy.stats.qmc``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from toolkit.errors import InputError

#: a relative (``*_scale``) error stops here: δ = −1 would be a zero focal length, depth or stiffness
PHYSICAL_SCALE_MIN = -0.999


def check_seed(seed, what: str = "seed") -> int:
    """``seed`` as an int, or an :class:`InputError` unless it is an integer ≥ 0 (numpy's and scipy's generators
    take non-negative seeds only).

    >>> check_seed(3)
    3
    >>> check_seed(-1)
    Traceback (most recent call last):
    ...
    toolkit.errors.InputError: seed must be an integer ≥ 0, got -1
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{what} must be an integer ≥ 0, got {seed!r}")
    return int(seed)


@dataclass(frozen=True)
class ErrorParam:
    """One calibration-error parameter.

    Parameters
    ----------
    sensor : str
        Sensor name (``cameras.<name>`` or ``force_sensors.<name>`` in files).
    name : str
        Parameter name, e.g. ``handeye_yaw_deg``; its suffix gives the unit.
    lo, hi : float
        Range in file units; ``lo ≤ 0 ≤ hi`` is not required.
    unit : str
    description : str
    """

    sensor: str
    name: str
    lo: float
    hi: float
    unit: str
    description: str = ""

    @property
    def key(self) -> str:
        """``sensor.name``, the parameter's name in results."""
        return f"{self.sensor}.{self.name}"


@dataclass(frozen=True)
class ErrorBox:
    """A box of calibration errors."""

    params: tuple[ErrorParam, ...]

    @property
    def dim(self) -> int:
        return len(self.params)

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.params]

    @property
    def lo(self) -> np.ndarray:
        return np.array([p.lo for p in self.params], float)

    @property
    def hi(self) -> np.ndarray:
        return np.array([p.hi for p in self.params], float)

    def index(self, key: str) -> int:
        """Position of parameter ``sensor.name`` in θ."""
        try:
            return self.keys.index(key)
        except ValueError:
            raise InputError(f"unknown error parameter {key!r}; known: {', '.join(self.keys)}") from None

    def nominal(self) -> np.ndarray:
        """θ = 0 (no calibration error)."""
        return np.zeros(self.dim)

    def scaled(self, factor: float) -> ErrorBox:
        """The box with every range scaled about 0 by ``factor``; a relative (``*_scale``) error's bounds stop at
        :data:`PHYSICAL_SCALE_MIN` (−99.9 %: beyond −1 a focal length, depth or stiffness would vanish or change
        sign)."""
        def cut(p: ErrorParam, x: float) -> float:
            return max(x, PHYSICAL_SCALE_MIN) if p.name.endswith("_scale") else x

        return ErrorBox(tuple(ErrorParam(p.sensor, p.name, cut(p, p.lo * factor), cut(p, p.hi * factor), p.unit,
                                         p.description) for p in self.params))

    def to_physical(self, u: np.ndarray) -> np.ndarray:
        """Map points of the unit cube ``[0, 1]^d`` to the box."""
        u = np.asarray(u, float)
        return self.lo + u * (self.hi - self.lo)

    def sample(self, n: int, method: str = "sobol", seed: int = 0) -> np.ndarray:
        """``n`` points of the box (n × dim).

        Parameters
        ----------
        method : {"sobol", "lhs", "random"}
            Scrambled Sobol, Latin hypercube (scipy.stats.qmc) or uniform.
            Sobol' points are balanced in sets of 2^k only; scipy's warning
            for another ``n`` is not passed on (``taskfn report`` says it in
            one line).
        seed : int
            ≥ 0.

        Raises
        ------
        InputError
            A negative or non-integer ``seed``, an unknown ``method``.
        """
        seed = check_seed(seed)
        if self.dim == 0:
            return np.zeros((n, 0))
        if method == "sobol":
            with warnings.catch_warnings():   # scipy warns when n is not a power of 2 (the report says so)
                warnings.filterwarnings("ignore", message="The balance properties of Sobol", category=UserWarning)
                u = qmc.Sobol(d=self.dim, scramble=True, seed=seed).random(n)
        elif method == "lhs":
            u = qmc.LatinHypercube(d=self.dim, seed=seed).random(n)
        elif method == "random":
            u = np.random.default_rng(seed).random((n, self.dim))
        else:
            raise InputError(f"sampling method must be 'sobol', 'lhs' or 'random', got {method!r}")
        return self.to_physical(u)

    def grid(self, keys: Sequence[str], counts: Sequence[int], fixed: dict[str, float] | None = None) -> np.ndarray:
        """Full-factorial grid over ``keys`` (others held at ``fixed`` or 0).

        Returns an array ``(prod(counts), dim)``, the last key varying fastest.
        """
        if len(keys) != len(counts):
            raise InputError(f"grid: {len(keys)} parameters but {len(counts)} counts")
        axes = []
        for k, c in zip(keys, counts):
            p = self.params[self.index(k)]
            axes.append(np.linspace(p.lo, p.hi, int(c)))
        base = self.nominal()
        for k, v in (fixed or {}).items():
            base[self.index(k)] = v
        mesh = np.meshgrid(*axes, indexing="ij")
        pts = np.tile(base, (mesh[0].size, 1))
        for k, m in zip(keys, mesh):
            pts[:, self.index(k)] = m.reshape(-1)
        return pts

    def corners(self) -> np.ndarray:
        """All ``2^dim`` vertices (only for small boxes)."""
        if self.dim > 16:
            raise InputError(f"corners: 2^{self.dim} vertices is too many")
        g = np.array(np.meshgrid(*[[p.lo, p.hi] for p in self.params], indexing="ij")).reshape(self.dim, -1).T
        return g
