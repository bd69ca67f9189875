"""Sampled-data limits of the gain λ and of the damping B (python-control).

The paper's loop (eq. 10, ``v_r = −λ Σ κ_i ê_i``) is not continuous: each
camera gives a new ``ê_i`` every vision period ``T_v`` (80 ms), the second
camera 40 ms after the first, the force sensor every ``T_f`` (10 ms), and
the robot tracks the commanded velocity with a first-order lag ``τ_r``.
Linearised about the goal, every estimated task is ``ê_i = M_i x`` (x the
pose error of the end effector, M_i of eq. 15/17/26), so two discrete-time
models follow:

* **single rate** (one sensor set, period ``T``, ``d`` periods of latency):
  ``e_{k+1} = e_k − λ T M e_{k−d}``; for each eigenvalue μ of ``M`` the
  characteristic polynomial is ``z^{d+1} − z^d + λ T μ`` (:func:`single_rate_radius`).
* **multi rate** (:func:`multirate_monodromy`): a tick of ``T_f``; camera
  ``i`` (file order) samples at tick ``round(i·T_delay/T_f)`` of every
  vision period and holds its ``ê_i``, the force sensor samples every tick,
  ``u = −λ Σ κ_i h_i`` is held over the tick, and the robot is
  ``ẋ = v, τ_r v̇ = u − v`` discretised with a zero-order hold
  (``control.c2d``). The product of the ``N = T_v/T_f`` tick maps over one
  vision period (the monodromy matrix Φ) is stable iff ``ρ(Φ) < 1``.
* **force loop** per direction (:func:`force_tick_radius`): the force task
  ``ê_f = B⁻¹ τ`` with ``τ = k x`` gives ``u = −a x`` with ``a = λ κ k / b``;
  without lag the condition is ``|1 − λ T_f κ k / b| < 1`` (for a lone force
  sensor, κ = 1: ``|1 − λ T_f k / b| < 1``); with the lag the tick map is
  ``A_d − B_d a [1 0]``.

All functions work on stacks of matrices (one per calibration error θ_j)
and return plain arrays; :mod:`toolkit.study.tune` uses them.
Velocities are ``[v; ω]`` in the end-effector frame; gains are in 1/s.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np

from toolkit.errors import InputError, NumericsError
from toolkit.paper.system import Rates, System

#: ρ is "stable" when ≤ 1 − RHO_TOL (floating-point guard; never test ρ < 1 exactly)
RHO_TOL = 1e-9
#: relative precision of the bisections on λ and on b
BISECT_RTOL = 1e-4


# ---------------------------------------------------------------------------
# single-rate model  e_{k+1} = e_k − λ T M e_{k−d}
# ---------------------------------------------------------------------------
def single_rate_matrix(M: np.ndarray, lam: float, T: float, d: int = 0) -> np.ndarray:
    """Closed-loop state matrix of ``e_{k+1} = e_k − λ T M e_{k−d}``.

    State ``[e_k; e_{k−1}; …; e_{k−d}]`` (dimension ``n(d+1)``); works on a
    stack ``(..., n, n)``.
    """
    M = np.asarray(M, float)
    n = M.shape[-1]
    N = n * (d + 1)
    A = np.zeros((*M.shape[:-2], N, N))
    A[..., :n, :n] = np.eye(n)
    A[..., :n, d * n:] -= lam * T * M
    for j in range(1, d + 1):
        A[..., j * n:(j + 1) * n, (j - 1) * n:j * n] = np.eye(n)
    return A


def single_rate_system(M: np.ndarray, lam: float, T: float, d: int = 0) -> control.StateSpace:
    """The same loop built from python-control blocks (for one ``M``).

    Plant: the discrete integrator ``e_{k+1} = e_k + T u_k`` followed by a
    ``d``-sample delay line; controller: ``u = −λ M e``; closed with
    ``control.feedback``. Its poles equal the eigenvalues of
    :func:`single_rate_matrix` (tested).
    """
    M = np.asarray(M, float)
    n = M.shape[0]
    integ = control.ss(np.eye(n), T * np.eye(n), np.eye(n), np.zeros((n, n)), T)
    plant = integ
    if d > 0:
        # delay line on the measurement: y_k = e_{k-d}
        N = n * d
        Ad = np.zeros((N, N))
        for j in range(1, d):
            Ad[j * n:(j + 1) * n, (j - 1) * n:j * n] = np.eye(n)
        Bd = np.zeros((N, n))
        Bd[:n] = np.eye(n)
        Cd = np.zeros((n, N))
        Cd[:, (d - 1) * n:] = np.eye(n)
        delay = control.ss(Ad, Bd, Cd, np.zeros((n, n)), T)
        plant = control.series(integ, delay)
    K = control.ss([], [], [], lam * M, T)
    return control.feedback(plant, K, sign=-1)


def single_rate_radius(mu: np.ndarray, lam: float | np.ndarray, T: float, d: int = 0) -> np.ndarray:
    """Spectral radius of the single-rate loop for eigenvalue(s) μ of ``M``.

    Roots of ``z^{d+1} − z^d + λ T μ = 0`` (companion eigenvalues), any
    broadcastable shapes of ``μ`` (complex) and ``λ``.
    """
    a = np.asarray(lam, float) * T * np.asarray(mu, complex)
    if d == 0:
        return np.abs(1.0 - a)
    shape = a.shape
    a = a.reshape(-1)
    C = np.zeros((a.size, d + 1, d + 1), complex)
    C[:, 0, 0] = 1.0
    C[:, 0, d] = -a
    for j in range(1, d + 1):
        C[:, j, j - 1] = 1.0
    return np.abs(np.linalg.eigvals(C)).max(axis=-1).reshape(shape)


# ---------------------------------------------------------------------------
# robot lag and the multi-rate model
# ---------------------------------------------------------------------------
def robot_tick(h: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of one axis ``ẋ = v, τ v̇ = u − v`` over ``h`` (``control.c2d``).

    Returns ``(Ad, Bd)`` (2×2, 2×1); with ``τ = 0`` the robot tracks
    exactly and the state is ``x`` alone: ``(1, h)``.
    """
    if tau <= 0:
        return np.array([[1.0]]), np.array([[h]])
    c = control.ss([[0.0, 1.0], [0.0, -1.0 / tau]], [[0.0], [1.0 / tau]], np.eye(2), np.zeros((2, 1)))
    dsys = control.c2d(c, h, "zoh")
    return np.asarray(dsys.A, float), np.asarray(dsys.B, float)


@dataclass(frozen=True)
class Schedule:
    """When each sensor of a combination samples, in ticks of ``T_f``.

    Attributes
    ----------
    ticks : int
        Ticks per vision period ``N = T_v / T_f``.
    tick : float
        ``T_f`` [s].
    offsets : dict sensor → int or None
        Tick of the vision period at which a camera samples; ``None`` for a
        sensor sampled every tick (force).
    """

    ticks: int
    tick: float
    offsets: dict


def schedule(system: System, rates: Rates | None = None) -> Schedule:
    """Sampling schedule of a system: cameras ``i·T_delay`` apart, force every tick."""
    r = rates or system.rates
    N = round(r.vision_period / r.force_period)
    if N < 1 or abs(N * r.force_period - r.vision_period) > 1e-9 * r.vision_period + 1e-12:
        raise InputError(f"vision period {r.vision_period * 1e3:g} ms is not a multiple of the force period "
                         f"{r.force_period * 1e3:g} ms; the multi-rate model needs an integer ratio")
    off = {}
    for i, c in enumerate(system.cameras):
        off[c] = round(i * r.inter_camera_delay / r.force_period) % N
    for f in system.force_sensors:
        off[f] = None
    return Schedule(N, r.force_period, off)


def multirate_monodromy(Ms: Mapping[str, np.ndarray], weights: Mapping[str, float], lam: float,
                        sched: Schedule, tau: float) -> np.ndarray:
    """Monodromy matrix Φ of the multi-rate loop over one vision period.

    (``MultirateLoop(..., delay=d)`` adds a computation delay of ``d`` ticks:
    a sample taken at tick j is used from tick j + d.)

    Parameters
    ----------
    Ms : dict sensor → (N_s, 6, 6) stack of ``M_i`` (or (6, 6))
    weights : dict sensor → κ_i (sensors with κ = 0 are dropped)
    lam : float
        λ [1/s].
    sched : Schedule
    tau : float
        Robot lag ``τ_r`` [s].

    Returns
    -------
    (N_s, n, n) array, ``n = 6·(1 + [τ>0] + #sensors)``; state
    ``[x; v; h_1; …]`` at the start of a vision period (before sampling).
    """
    return MultirateLoop(Ms, weights, sched, tau).monodromy(lam)


class MultirateLoop:
    """The multi-rate loop of one combination over a stack of samples.

    The sampling maps ``S_j`` (``h_i ← M_i x`` for the sensors sampling at
    tick ``j``) depend on the samples but not on λ; the propagation ``P(λ)``
    (``[x; v] ← A_d [x; v] − λ B_d Σ κ_i h_i``) depends on λ but not on the
    samples. Both are built once; ``Φ(λ) = Π_j P(λ) S_j``.
    """

    def __init__(self, Ms: Mapping[str, np.ndarray], weights: Mapping[str, float], sched: Schedule, tau: float,
                 delay: int = 0):
        self.names = [s for s, k in weights.items() if k != 0.0]
        if not self.names:
            raise InputError("combination has no sensor with κ > 0")
        if delay < 0:
            raise InputError(f"computation delay must be ≥ 0 ticks, got {delay}")
        stacks = [np.asarray(Ms[s], float) for s in self.names]
        self.single = stacks[0].ndim == 2
        stacks = [S[None] if S.ndim == 2 else S for S in stacks]
        Ns = stacks[0].shape[0]
        Ad, Bd = robot_tick(sched.tick, tau)
        self.q = Ad.shape[0]
        nr = 6 * self.q
        m = len(self.names)
        self.delay = int(delay)
        nb = nr + 6 * m                    # start of the delay line x_{j-1}, …, x_{j-d}
        n = nb + 6 * self.delay
        self.n, self.nr, self.nb, self.sched = n, nr, nb, sched
        self.kappa = np.array([weights[s] for s in self.names], float)
        self.Adk = np.kron(Ad, np.eye(6))
        self.Bdk = np.kron(Bd, np.eye(6))
        src = 0 if self.delay == 0 else nb + 6 * (self.delay - 1)   # the pose the sensors see
        self.S = []
        cache: dict[tuple, np.ndarray] = {}
        for j in range(sched.ticks):
            active = tuple(i for i, s in enumerate(self.names) if sched.offsets.get(s) in (None, j))
            if active not in cache:
                S = np.broadcast_to(np.eye(n), (Ns, n, n)).copy()
                for i in active:
                    r0 = nr + 6 * i
                    S[:, r0:r0 + 6, :] = 0.0
                    S[:, r0:r0 + 6, src:src + 6] = stacks[i]
                cache[active] = S
            self.S.append(cache[active])

    def propagation(self, lam: float) -> np.ndarray:
        """``P(λ)`` (n × n), shared by all samples; also shifts the delay line."""
        n, nr, nb = self.n, self.nr, self.nb
        P = np.eye(n)
        P[:nr, :nr] = self.Adk
        for i, k in enumerate(self.kappa):
            r0 = nr + 6 * i
            P[:nr, r0:r0 + 6] = -lam * k * self.Bdk
        if self.delay:
            P[nb:, nb:] = 0.0
            P[nb:nb + 6, :6] = np.eye(6)                       # x_{j-1} ← x_j
            for k in range(1, self.delay):
                P[nb + 6 * k:nb + 6 * k + 6, nb + 6 * (k - 1):nb + 6 * k] = np.eye(6)
        return P

    def monodromy(self, lam: float) -> np.ndarray:
        P = self.propagation(lam)
        Phi = P @ self.S[0]
        for S in self.S[1:]:
            Phi = P @ (S @ Phi)
        return Phi[0] if self.single else Phi

    def radius(self, lam: float) -> np.ndarray:
        """``ρ(Φ(λ))`` per sample."""
        return spectral_radius(self.monodromy(lam))


def spectral_radius(A: np.ndarray) -> np.ndarray:
    """ρ of a matrix or a stack."""
    return np.abs(np.linalg.eigvals(np.asarray(A, float))).max(axis=-1)


def multirate_radius(Ms, weights, lam, sched, tau) -> np.ndarray:
    """``ρ(Φ)`` per sample (per vision period)."""
    return MultirateLoop(Ms, weights, sched, tau).radius(lam)


# ---------------------------------------------------------------------------
# limits by bisection
# ---------------------------------------------------------------------------
def largest_stable(radius: Callable[[float], float], hi0: float, rtol: float = BISECT_RTOL, lo0: float = 0.0) -> float:
    """Largest ``p`` with ``radius(q) < 1`` for all ``0 < q ≤ p`` (first crossing).

    ``radius`` is the worst-case spectral radius as a function of a gain.
    A grid of 64 points up to ``hi0`` (grown ×4 until unstable) brackets the
    first unstable value, then bisection refines it.
    """
    hi = hi0
    for _ in range(40):
        grid = np.linspace(lo0, hi, 65)[1:]
        # the first unstable grid point: the points after it are not evaluated
        i = next((j for j, g in enumerate(grid) if radius(g) >= 1.0 - RHO_TOL), None)
        if i is not None:
            b = grid[i]
            a = grid[i - 1] if i > 0 else lo0
            break
        hi *= 4.0
    else:
        return float("inf")
    while b - a > rtol * b:
        c = 0.5 * (a + b)
        if radius(c) < 1.0 - RHO_TOL:
            a = c
        else:
            b = c
    return float(a)


def fastest(radius: Callable[[float], float], hi: float, n: int = 64) -> tuple[float, float]:
    """``argmin_λ`` of the worst-case ρ on ``(0, hi]`` (grid then golden refinement)."""
    from scipy.optimize import minimize_scalar

    grid = np.linspace(hi / n, hi, n)
    vals = np.array([radius(g) for g in grid])
    i = int(np.argmin(vals))
    a = grid[max(i - 1, 0)] if i > 0 else grid[0] * 0.5
    b = grid[min(i + 1, n - 1)]
    res = minimize_scalar(radius, bounds=(a, b), method="bounded", options={"xatol": BISECT_RTOL * b})
    if res.fun < vals[i]:
        return float(res.x), float(res.fun)
    return float(grid[i]), float(vals[i])


def convergence_time(rho: float, period: float, initial: float, target: float) -> float:
    """Asymptotic time for an error to shrink from ``initial`` to ``target``: ``T ln(e0/e) / (−ln ρ)`` [s]."""
    if rho >= 1.0:
        return float("inf")
    if rho <= 0.0:
        return period
    return float(period * np.log(initial / target) / (-np.log(rho)))


# ---------------------------------------------------------------------------
# the force loop per direction
# ---------------------------------------------------------------------------
def force_tick_radius(a: np.ndarray, h: float, tau: float, delay: int = 0) -> np.ndarray:
    """ρ of the per-direction force loop ``u = −a x`` (``a = λ κ k / b`` [1/s]) per tick.

    Without lag: ``|1 − a h|``; with lag ``τ``: eigenvalues of
    ``A_d − B_d a [1 0]`` (complex ``a`` allowed). With a computation delay
    of ``delay`` ticks the force acting at tick j is the one sampled at
    ``j − delay`` (state augmented with a delay line).
    """
    a = np.asarray(a, complex)
    Ad, Bd = robot_tick(h, tau)
    if delay > 0:
        q = Ad.shape[0]
        n = q + delay
        shape = a.shape
        af = a.reshape(-1)
        A = np.zeros((af.size, n, n), complex)
        A[:, :q, :q] = Ad
        A[:, :q, n - 1] = -Bd[:, 0][None, :] * af[:, None]     # u = −a x_{j−d}
        A[:, q, 0] = 1.0                                      # x_{j−1} ← x_j
        for k in range(1, delay):
            A[:, q + k, q + k - 1] = 1.0
        return np.abs(np.linalg.eigvals(A)).max(axis=-1).reshape(shape)
    if Ad.shape[0] == 1:
        return np.abs(1.0 - a * h)
    # 2×2 closed loop: [[a11 - b1 a, a12], [a21 - b2 a, a22]]
    a11 = Ad[0, 0] - Bd[0, 0] * a
    a21 = Ad[1, 0] - Bd[1, 0] * a
    a12, a22 = Ad[0, 1], Ad[1, 1]
    tr = a11 + a22
    det = a11 * a22 - a12 * a21
    disc = np.sqrt(tr * tr - 4 * det + 0j)
    return np.maximum(np.abs(0.5 * (tr + disc)), np.abs(0.5 * (tr - disc)))


def force_gain_limit(h: float, tau: float, delay: int = 0) -> float:
    """Largest ``a = λ κ k / b`` [1/s] with a stable per-direction force loop (real a > 0).

    Without lag and delay ``2 / h``.
    """
    return largest_stable(lambda a: float(force_tick_radius(np.array([a]), h, tau, delay)[0]), 2.0 / h)


def force_stability_map(lams: np.ndarray, bs: np.ndarray, k_range: Sequence[float], kappa: float, h: float,
                        tau: float, delay: int = 0) -> np.ndarray:
    """Worst ρ over ``k ∈ {k_lo, k_hi}`` on a (λ, b) grid → array (len(bs), len(lams)).

    ρ is monotone in ``a`` up to the limit, so the two ends of the stiffness
    range bound the whole interval from the unstable side.
    """
    L, Bg = np.meshgrid(np.asarray(lams, float), np.asarray(bs, float))
    out = np.zeros_like(L)
    for k in k_range:
        out = np.maximum(out, force_tick_radius(L * kappa * k / Bg, h, tau, delay))
    return out


def smallest_safe_damping(lam: float, kappa: float, k_max: float, h: float, tau: float, delay: int = 0) -> float:
    """``b_min = λ κ k_max / a_max`` [N·s/m]: the smallest stable damping at gain λ."""
    return float(lam * kappa * k_max / force_gain_limit(h, tau, delay))


# ---------------------------------------------------------------------------
# convergence histories
# ---------------------------------------------------------------------------
def pixel_map(system: System) -> dict[str, np.ndarray]:
    """Nominal first-order map pose error x → feature error [px]: ``f·L W`` (2p×6) per camera.

    The image points' motion, whatever the features the controller servoes: a 2.5-D camera's ``L`` is the
    point interaction matrix (eq. 16) of its target points.
    """
    import dataclasses

    out = {}
    for n, c in system.cameras.items():
        m = (dataclasses.replace(c, features="points") if c.is_25d else c).matrices(None)
        L = np.asarray(m["L_true"], float)
        W = np.asarray(m["W"], float)
        out[n] = c.intrinsics.fx * (L @ W)
    return out


def history(Ms1: Mapping[str, np.ndarray], weights, lam, sched, tau, x0: np.ndarray, periods: int,
            delay: int = 0) -> np.ndarray:
    """Pose error x (6) at the start of each vision period, ``(periods + 1, 6)``.

    Starts at rest with every held task equal to ``M_i x0`` (all sensors sampled). An unstable loop's error
    overflows: from the first period where it is no longer finite, the rows are ``inf``.
    """
    loop = MultirateLoop(Ms1, weights, sched, tau, delay)
    Phi = loop.monodromy(lam)
    z = np.zeros(Phi.shape[0])
    z[:6] = x0
    for i, s in enumerate(loop.names):
        z[loop.nr + 6 * i:loop.nr + 6 * i + 6] = np.asarray(Ms1[s], float) @ x0
    for k in range(loop.delay):
        z[loop.nb + 6 * k:loop.nb + 6 * k + 6] = x0
    xs = [z[:6].copy()]
    for _ in range(periods):
        with np.errstate(over="ignore", invalid="ignore"):   # an unstable loop overflows: reported as ∞ below
            z = Phi @ z
        if not np.all(np.isfinite(z)):
            xs.extend([np.full(6, np.inf)] * (periods + 1 - len(xs)))
            break
        xs.append(z[:6].copy())
    return np.array(xs)


# ---------------------------------------------------------------------------
# the study for one combination
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GainLimits:
    """Sampled-data results for one combination (worst case over the samples).

    Attributes (units)
    ------------------
    combination : str
    lambda_max : float
        Largest stable λ of the multi-rate loop [1/s].
    lambda_fast : float
        λ minimising the worst ρ per vision period [1/s]; ``rho_fast`` that ρ.
    lambda_max_single : dict d → float
        Limit of the single-rate model ``e_{k+1} = e_k − λ T_v M e_{k−d}``.
    worst_index : int
        Sample with the largest ρ at ``lambda_fast``.
    """

    combination: str
    lambda_max: float
    lambda_fast: float
    rho_fast: float
    lambda_max_single: dict
    worst_index: int

    def as_dict(self) -> dict:
        return {"combination": self.combination, "lambda_max_per_s": self.lambda_max,
                "lambda_fast_per_s": self.lambda_fast, "rho_fast": self.rho_fast,
                "lambda_max_single_rate_per_s": {f"d={d}": v for d, v in self.lambda_max_single.items()},
                "worst_index": self.worst_index}


def gain_limits(Ms: Mapping[str, np.ndarray], combination: str, weights: Mapping[str, float], sched: Schedule,
                tau: float, vision_period: float, delays: Sequence[int] = (0, 1), delay: int = 0) -> GainLimits:
    """Sampled-data λ limits of one combination over a stack of samples."""
    w = {s: k for s, k in weights.items() if k != 0.0}
    loop = MultirateLoop(Ms, w, sched, tau, delay)

    def rad(lam: float) -> float:
        return float(loop.radius(lam).max())

    hi0 = 4.0 / vision_period
    lmax = largest_stable(rad, hi0)
    if not np.isfinite(lmax) or lmax <= 0:
        raise NumericsError(f"combination {combination!r}: no stable gain found (λ_max = {lmax}); "
                            "is every direction observed by some sensor with κ > 0?")
    lfast, rfast = fastest(rad, lmax)
    Mc = sum(k * np.asarray(Ms[s], float) for s, k in w.items())
    mu = np.linalg.eigvals(Mc)
    single = {}
    for d in delays:
        single[int(d)] = largest_stable(lambda lam, d=d: float(single_rate_radius(mu, lam, vision_period, d).max()), hi0)
    worst = int(np.argmax(loop.radius(lfast)))
    return GainLimits(combination, lmax, lfast, rfast, single, worst)
