"""Euclidean homography of a planar target and the 2.5-D visual-servoing features.

The measurement pipeline of 2.5-D visual servoing (Malis, Chaumette & Boudet
1999) for one camera looking at a planar target:

1. :func:`homography_dlt` — the Euclidean homography ``H`` from ≥ 4 coplanar
   points in normalised image coordinates (normalised DLT, Hartley 1997);
2. :func:`decompose_homography` — its analytical decomposition into up to four
   ``(cRc*, ctc*/d*, n*)`` (Malis & Vargas 2007, INRIA RR-6303);
3. :func:`select_solution` — the physically valid solution closest to a prior
   normal;
4. :func:`features_25d` — the features ``(x, y, log ρ, θu)``.

Frames and notation (``docs/conventions.md``): *c* is the current camera,
*c** the camera at the desired pose. A point of the target is ``c*P`` in *c**
and ``cP = cRc* c*P + ctc*`` in *c*. The target plane is ``n*ᵀ c*P = d*`` in
*c** (``n*`` unit, ``d* > 0`` [m] the distance of *c** to the plane). Then

``cP = (cRc* + ctc* n*ᵀ / d*) c*P = H c*P``,   ``H = R + t n*ᵀ``   (Euclidean homography),

with ``R = cRc*`` and ``t = ctc* / d*`` (dimensionless). For the normalised
points ``m = cP / Z`` and ``m* = c*P / Z*`` (third coordinate 1),
``Z m = Z* H m*``: the image points obey ``p ∝ H p*``.

Throughout, ``t`` denotes the scaled translation ``ctc*/d*`` [-] and
``t_star = Rᵀ t = -c*tc/d*`` the same vector expressed in *c**.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from toolkit.errors import InputError, NumericsError
from toolkit.models import backend as bk
from toolkit.models.geometry import r2thetau

__all__ = [
    "PURE_ROTATION_TOL",
    "VISIBILITY_MARGIN",
    "Features25D",
    "HomographySolution",
    "decompose_homography",
    "features_25d",
    "features_25d_expr",
    "homography_dlt",
    "measured_homography",
    "middle_singular_value",
    "select_solution",
    "select_solution_expr",
]

#: smallest admissible ``n*ᵀ m*`` of a reference point (``= d*/Z*`` [-]) for a solution to be "in front"
VISIBILITY_MARGIN = 1e-9
#: ``‖t‖ = ‖ctc*‖/d*`` [-] below which the plane normal is unobservable (pure rotation)
PURE_ROTATION_TOL = 1e-8
#: relative rank threshold of the DLT system (points in a degenerate configuration below it)
_DLT_RANK_TOL = 1e-12
#: guard of the scalings at S = 0 (pure rotation); far below any meaningful |S|
_TINY = 1e-300
#: middle_singular_value (symbols): the three singular values count as equal below this spread p/q [-]
_EQUAL_SV = 1e-15


class HomographySolution(NamedTuple):
    """One solution ``H = cRc_star + t n_starᵀ`` of the decomposition.

    Attributes
    ----------
    cRc_star : (3, 3)
        Rotation of the desired camera frame *c** in the current frame *c*.
    t : (3,) or (3, 1)
        ``ctc* / d*`` [-]: origin of *c** in *c*, divided by the plane distance ``d*``.
    n_star : (3,) or (3, 1)
        Unit normal of the target plane in *c** (zero when undefined: pure rotation).
    """

    cRc_star: Any
    t: Any
    n_star: Any


class Features25D(NamedTuple):
    """2.5-D features of one camera (Malis, Chaumette & Boudet 1999).

    Attributes
    ----------
    xy : (2,)
        Current normalised coordinates ``(x, y)`` of the reference point [-].
    log_rho : float
        ``log(Z/Z*)`` of the reference point [-].
    thetau : (3,)
        ``θu`` [rad] of ``c*Rc`` (see :func:`features_25d`).
    solution : HomographySolution
        The selected decomposition the features were computed from.
    """

    xy: np.ndarray
    log_rho: float
    thetau: np.ndarray
    solution: HomographySolution

    @property
    def s(self) -> np.ndarray:
        """The feature vector ``[x, y, log ρ, θu]`` (6,)."""
        return np.concatenate([self.xy, [self.log_rho], self.thetau])


def _points(name: str, p: Any) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(f"{name} must be an N×2 array of normalised image points, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains non-finite values")
    return a


def _normalising_similarity(p: np.ndarray) -> np.ndarray:
    """Hartley's normalisation: centroid to 0, mean distance to √2 (3×3)."""
    c = p.mean(axis=0)
    d = np.sqrt(((p - c) ** 2).sum(axis=1)).mean()
    if d <= 0.0:
        raise NumericsError("homography_dlt: all points coincide")
    k = np.sqrt(2.0) / d
    return np.array([[k, 0.0, -k * c[0]], [0.0, k, -k * c[1]], [0.0, 0.0, 1.0]])


def homography_dlt(p: Any, p_star: Any) -> np.ndarray:
    """Euclidean homography ``H`` with ``p ∝ H p*`` from ≥ 4 coplanar points.

    Normalised DLT: each point set is centred and scaled (Hartley), the
    2N×9 system ``[p]× H p* = 0`` (two rows per point) is solved by SVD, the
    result de-normalised, then scaled to the Euclidean homography
    ``H = cRc* + (ctc*/d*) n*ᵀ``: its middle singular value is set to 1 and
    its sign chosen so that every ``ρ_i = Z_i/Z*_i = e₃ᵀ H m*_i`` is, on the
    whole, positive (``Σ_i e₃ᵀ H m*_i > 0``).

    Parameters
    ----------
    p : (N, 2) array_like
        Current normalised image coordinates ``(x, y) = (X/Z, Y/Z)`` in *c* [-].
    p_star : (N, 2) array_like
        Desired normalised image coordinates in *c** [-], same order.

    Returns
    -------
    (3, 3) ndarray
        ``H`` (numpy only).

    Raises
    ------
    InputError
        Wrong shapes, fewer than 4 points or non-finite values.
    NumericsError
        The points do not determine a homography (e.g. 3 of 4 collinear).

    Examples
    --------
    >>> import numpy as np
    >>> ps = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [0.1, 0.1]])
    >>> np.allclose(homography_dlt(ps + 0.05, ps), [[1, 0, 0.05], [0, 1, 0.05], [0, 0, 1]])
    True
    """
    p, p_star = _points("p", p), _points("p_star", p_star)
    if p.shape != p_star.shape or p.shape[0] < 4:
        raise InputError(f"p and p_star must both be N×2 with N ≥ 4, got {p.shape} and {p_star.shape}")
    T, Ts = _normalising_similarity(p), _normalising_similarity(p_star)
    q = p @ T[:2, :2].T + T[:2, 2]
    qs = np.column_stack([p_star @ Ts[:2, :2].T + Ts[:2, 2], np.ones(len(p))])
    zero = np.zeros_like(qs)
    rows_x = np.hstack([zero, -qs, q[:, 1:2] * qs])  # y (h3·m*) - (h2·m*) = 0
    rows_y = np.hstack([qs, zero, -q[:, 0:1] * qs])  # (h1·m*) - x (h3·m*) = 0
    _, sv, Vt = np.linalg.svd(np.vstack([rows_x, rows_y]))
    if sv[7] <= _DLT_RANK_TOL * sv[0]:
        raise NumericsError(
            f"homography_dlt: degenerate point configuration (singular values {sv[7]:.3g} ≤ {_DLT_RANK_TOL:g}·{sv[0]:.3g})"
        )
    H = np.linalg.solve(T, Vt[-1].reshape(3, 3) @ Ts)
    H /= np.linalg.svd(H, compute_uv=False)[1]
    m_star = np.column_stack([p_star, np.ones(len(p))])
    return H if (m_star @ H[2]).sum() > 0.0 else -H


def _sign(x: Any) -> Any:
    """+1 for ``x ≥ 0``, −1 otherwise (any backend, no value branch)."""
    if bk.is_symbolic(x):
        import casadi as ca

        return ca.if_else(x >= 0, 1.0, -1.0)
    return np.where(np.asarray(x) >= 0, 1.0, -1.0)


def _fmax(a: Any, b: Any) -> Any:
    if bk.is_symbolic(a, b):
        import casadi as ca

        return ca.fmax(a, b)
    return np.maximum(a, b)


def _where(c: Any, a: Any, b: Any) -> Any:
    if bk.is_symbolic(c, a, b):
        import casadi as ca

        return ca.if_else(c, a, b)
    return np.where(c, a, b)


def _row_candidates(s11, s12, s13, s22, s23, s33):
    """The two normal directions ``(n'_a, n'_b)`` read from each row of ``S``.

    With ``S = a bᵀ + b aᵀ`` (``a = n*``, ``b = t_star + ‖t_star‖² n*/2``),
    row ``i`` gives ``n'_j = s_ij ± (a_j b_i − a_i b_j)`` ∝ ``a`` or ``b``,
    ``(a_j b_i − a_i b_j)² = s_ij² − s_ii s_jj`` (the opposite of a principal
    minor of ``S``, ≥ 0) and the relative sign of the two off-diagonal terms
    is ``sign(s_ij s_ik − s_ii s_jk)``.
    """
    m11 = bk.sqrt(_fmax(s23 * s23 - s22 * s33, _TINY))
    m22 = bk.sqrt(_fmax(s13 * s13 - s11 * s33, _TINY))
    m33 = bk.sqrt(_fmax(s12 * s12 - s11 * s22, _TINY))
    e1 = _sign(s12 * s13 - s11 * s23)
    e2 = _sign(s12 * s23 - s22 * s13)
    e3 = _sign(s13 * s23 - s33 * s12)
    return (
        (bk.vec(s11, s12 + m33, s13 + e1 * m22), bk.vec(s11, s12 - m33, s13 - e1 * m22)),
        (bk.vec(s12 + m33, s22, s23 + e2 * m11), bk.vec(s12 - m33, s22, s23 - e2 * m11)),
        (bk.vec(s13 + m22, s23 + e3 * m11, s33), bk.vec(s13 - m22, s23 - e3 * m11, s33)),
    )


def _unit(v: Any) -> Any:
    """``v / ‖v‖``, and 0 for ``v = 0`` (no NaN)."""
    return v / _fmax(bk.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), _TINY)


def decompose_homography(H: Any) -> list[HomographySolution]:
    """Analytical decomposition ``H = R + t n*ᵀ`` (Malis & Vargas 2007, INRIA RR-6303).

    All quantities come from ``S = HᵀH − I = a bᵀ + b aᵀ`` (``a = n*``,
    ``b = t_star + ‖t_star‖² n*/2``, ``t_star = Rᵀ t``), without SVD and
    without dividing by differences of singular values:

    * the two normals ``n_a, n_b`` are read from the row ``i`` of largest
      ``|s_ii|`` (see :func:`_row_candidates`);
    * with ``M_ii = s_jk² − s_jj s_kk`` (``{i, j, k} = {1, 2, 3}``, the
      opposites of the principal 2×2 minors, ≥ 0),
      ``ν = 2 √(1 + tr S − Σ M_ii) = 2 (1 + n*ᵀ t_star) = 2 det H``,
      ``ρ² = ‖2 n* + t_star‖² = 2 + tr S + ν`` and
      ``‖t_star‖² = 2 + tr S − ν``, evaluated as
      ``tr S − 2q/(1 + √(1 + q))`` with ``q = tr S − Σ M_ii`` (no
      cancellation when ``t → 0``);
    * ``t_star,a = ‖t_star‖/2 (ε ρ n_b − ‖t_star‖ n_a)``, ``ε = sign(s_ii)``;
      ``R_a = H (I − 2/ν t_star,a n_aᵀ)`` (``= H (I + t_star nᵀ)⁻¹``),
      ``t_a = R_a t_star,a``; and the same with *a* and *b* exchanged.

    Pure rotation (``H = R``, ``S = 0``, three equal singular values): the
    formulas stay finite and continuous — ``‖t_star‖ → 0`` gives ``t = 0``
    and ``R = H`` in all four solutions; the normal is undefined and is
    returned as a unit vector of the (noise) direction of ``S``, or as 0 when
    ``S`` is exactly 0. :func:`select_solution` handles that case.

    The body is backend-neutral: for CasADi ``SX``/``MX`` input it builds the
    expressions (row choice and signs through ``if_else``), for numbers it
    returns numpy arrays. It assumes the physical case ``det H > 0`` (both
    cameras on the same side of the plane, as :func:`homography_dlt` returns).

    Parameters
    ----------
    H : (3, 3)
        Euclidean homography (middle singular value 1), ``p ∝ H p*``.

    Returns
    -------
    list of 4 HomographySolution
        ``(R_a, t_a, n_a)``, ``(R_a, −t_a, −n_a)``, ``(R_b, t_b, n_b)``,
        ``(R_b, −t_b, −n_b)``; ``R = cRc*`` and ``t = ctc*/d*`` in *c*,
        ``n*`` in *c**. At most two of them are physically valid.

    Examples
    --------
    >>> import numpy as np
    >>> sols = decompose_homography(np.eye(3))
    >>> np.allclose(sols[0].cRc_star, np.eye(3)), np.allclose(sols[0].t, 0.0)
    (True, True)
    """
    if not bk.is_symbolic(H):
        H = np.asarray(H, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)):
            raise InputError(f"H must be a finite 3×3 matrix, got shape {H.shape}")
    I3 = bk.eye(3, like=H)
    S = H.T @ H - I3
    s11, s12, s13, s22, s23, s33 = S[0, 0], S[0, 1], S[0, 2], S[1, 1], S[1, 2], S[2, 2]
    # n'_a, n'_b are homogeneous of degree 1 in S: scale S to O(1) before reading them
    k = 1.0 / _fmax(_fmax(_fmax(abs(s11), abs(s22)), _fmax(abs(s33), abs(s12))), _fmax(_fmax(abs(s13), abs(s23)), _TINY))
    rows = _row_candidates(k * s11, k * s12, k * s13, k * s22, k * s23, k * s33)
    big1 = (abs(s11) >= abs(s22)) * (abs(s11) >= abs(s33))
    big2 = abs(s22) >= abs(s33)
    na = _unit(_where(big1, rows[0][0], _where(big2, rows[1][0], rows[2][0])))
    nb = _unit(_where(big1, rows[0][1], _where(big2, rows[1][1], rows[2][1])))
    eps = _sign(_where(big1, s11, _where(big2, s22, s33)))
    tr = s11 + s22 + s33
    q = tr - (s23 * s23 - s22 * s33) - (s13 * s13 - s11 * s33) - (s12 * s12 - s11 * s22)
    root = bk.sqrt(_fmax(1.0 + q, 0.0))
    nu = 2.0 * root
    te = bk.sqrt(_fmax(tr - 2.0 * q / (1.0 + root), 0.0))
    rho = bk.sqrt(_fmax(2.0 + tr + nu, 0.0))
    out = []
    for n1, n2 in ((na, nb), (nb, na)):
        ts = 0.5 * te * (eps * rho * n2 - te * n1)
        R = H - (2.0 / nu) * (H @ ts) @ n1.T if bk.is_symbolic(H) else H - (2.0 / nu) * np.outer(H @ ts, n1)
        t = R @ ts
        out += [HomographySolution(R, t, n1), HomographySolution(R, -t, -n1)]
    return out


def select_solution(
    solutions: list[HomographySolution],
    n_prior: Any,
    points_star: Any,
    margin: float = VISIBILITY_MARGIN,
    pure_rotation_tol: float = PURE_ROTATION_TOL,
    strict: bool = True,
) -> HomographySolution:
    """The physically valid solution whose normal is closest to a prior.

    A solution is valid when every reference point is in front of the
    desired camera: ``n*ᵀ m*_i = d*/Z*_i ≥ margin`` for all desired normalised
    points ``m*_i = (x*_i, y*_i, 1)``. Among the valid ones, the one with the
    largest ``n*ᵀ n_prior`` (smallest angle to the prior) is returned.

    Pure rotation first: the four solutions share ``‖t‖ = ‖ctc*‖/d*``
    (``= ‖t_star‖``); when it is at most ``pure_rotation_tol`` all ``R`` equal
    ``H`` and ``n*`` is unobservable (the decomposition's normals are then
    rounding directions), so the solution ``(R, t = 0, n* = n_prior/‖n_prior‖)``
    is returned without a visibility test. Numpy only (a discrete choice).

    Parameters
    ----------
    solutions : list of HomographySolution
        From :func:`decompose_homography` (numeric).
    n_prior : (3,) array_like
        Prior plane normal in *c** (e.g. the previous estimate), any length > 0.
    points_star : (N, 2) array_like
        Desired normalised image points ``(x*, y*)`` [-].
    margin : float
        Smallest admissible ``n*ᵀ m*`` [-].
    pure_rotation_tol : float
        ``‖t‖`` [-] below which a solution counts as a pure rotation.
    strict : bool
        ``False``: when no solution passes the visibility test, return the
        one whose normal is closest to the prior instead of raising. A
        controller needs this: with pixel noise and a motion close to a pure
        rotation the decomposed normals are noise (their error grows like
        noise / ‖t‖), every solution can fail the test, and the rotations
        of the solutions then nearly agree.

    Returns
    -------
    HomographySolution

    Raises
    ------
    InputError
        ``n_prior`` is not a non-zero 3-vector, or ``points_star`` is not N×2.
    NumericsError
        No solution is valid and the motion is not a pure rotation.
    """
    n_prior = np.asarray(n_prior, dtype=float).reshape(-1)
    if n_prior.shape != (3,) or not np.linalg.norm(n_prior) > 0.0:
        raise InputError(f"n_prior must be a non-zero 3-vector, got {n_prior!r}")
    m_star = np.column_stack([_points("points_star", points_star), np.ones(len(points_star))])
    sols = [HomographySolution(*(np.asarray(a, float).reshape(sh) for a, sh in zip(s, ((3, 3), (3,), (3,))))) for s in solutions]
    still = min(sols, key=lambda s: float(np.linalg.norm(s.t)))
    if np.linalg.norm(still.t) <= pure_rotation_tol:
        return HomographySolution(still.cRc_star, np.zeros(3), n_prior / np.linalg.norm(n_prior))
    valid = [s for s in sols if np.min(m_star @ s.n_star) >= margin]
    if not valid and not strict:
        valid = sols
    if not valid:
        raise NumericsError(
            f"select_solution: no solution puts all {len(m_star)} points in front of the camera "
            f"(n*ᵀm* ≥ {margin:g}) and the motion is not a pure rotation (‖t‖ = {np.linalg.norm(still.t):.3g})"
        )
    return max(valid, key=lambda s: float(s.n_star @ n_prior))


def features_25d(p: Any, p_star: Any, ref_index: int, n_prior: Any, strict: bool = True) -> Features25D:
    """2.5-D visual-servoing features of one camera (Malis et al. 1999).

    ``H`` from :func:`homography_dlt`, decomposed and selected with
    ``n_prior``; then, for the reference point ``ref_index``:

    * ``(x, y)``: its current normalised coordinates (measured);
    * ``log ρ``, ``ρ = Z/Z*``: from ``Z m = Z* H m*`` (third row, ``m₃ = 1``),
      ``ρ = e₃ᵀ (R + t n*ᵀ) m*``. It equals Malis' form
      ``det H · (n*ᵀ m*) / (nᵀ m)``, ``n = R n*`` (``det H = d/d*``,
      ``Z = d/(nᵀm)``, ``Z* = d*/(n*ᵀm*)``) but needs no normal, so it also
      holds for a pure rotation;
    * ``θu`` [rad] of ``c*Rc = cRc*ᵀ``, the current camera orientation in the
      desired frame. Its axis ``u`` is a fixed vector of ``c*Rc`` and so has
      the same coordinates in *c* and *c**. With the camera velocity
      ``[v; ω]`` expressed in the current frame *c* (as in
      :mod:`toolkit.models.features`), ``d(θu)/dt = L_ω ω`` with
      ``L_ω = I + θ/2 [u]× + (1 − sinc θ / sinc²(θ/2)) [u]×²`` (checked by
      finite differences in the tests); ``θu = 0`` at the desired pose, and
      since ``L_ω θu = θu``, ``ω = −λ θu`` gives ``d(θu)/dt = −λ θu``.
      (``θu`` of ``cRc*`` is the opposite vector.)

    Parameters
    ----------
    p, p_star : (N, 2) array_like
        Current and desired normalised points of the planar target [-], N ≥ 4.
    ref_index : int
        Index of the reference point.
    n_prior : (3,) array_like
        Prior plane normal in *c** used to select the solution.
    strict : bool
        Passed to :func:`select_solution` (``False``: a controller's measurement never raises for a noisy
        near-pure rotation).

    Returns
    -------
    Features25D
    """
    p_arr = _points("p", p)
    if not 0 <= int(ref_index) < len(p_arr):
        raise InputError(f"ref_index must be in [0, {len(p_arr)}), got {ref_index}")
    H = homography_dlt(p_arr, p_star)
    sol = select_solution(decompose_homography(H), n_prior, p_star, strict=strict)
    m_star = np.append(np.asarray(p_star, float)[int(ref_index)], 1.0)
    rho = float((sol.cRc_star[2] + sol.t[2] * sol.n_star) @ m_star)
    if not rho > 0.0:
        raise NumericsError(f"features_25d: depth ratio Z/Z* = {rho:.3g} of point {ref_index} is not positive")
    return Features25D(p_arr[int(ref_index)].copy(), float(np.log(rho)), r2thetau(sol.cRc_star.T), sol)


# -- the same pipeline as one expression (CasADi), for the derivatives of the analysis ----------------------------

def _cubic(H: Any) -> tuple[Any, Any, Any]:
    """``(q, p, r)`` of the trigonometric solution of ``HᵀH``'s characteristic cubic (CasADi)."""
    import casadi as ca

    B = H.T @ H
    q = (B[0, 0] + B[1, 1] + B[2, 2]) / 3.0
    C = B - q * (ca.SX.eye(3) if isinstance(B, ca.SX) else ca.MX.eye(3))
    p = ca.sqrt(ca.sumsqr(C) / 6.0)
    # clamped inside ±1: acos' is finite there, so a clamped r (rounding at a double root) has derivative 0, not NaN
    r = ca.fmin(ca.fmax(ca.det(C / ca.fmax(p, _TINY)) / 2.0, -1.0 + 1e-15), 1.0 - 1e-15)
    return q, p, r


def middle_singular_value(H: Any) -> Any:
    """Middle singular value of a 3×3 ``H`` [-], any backend.

    Numbers: numpy's SVD. Symbols: the middle eigenvalue of ``B = HᵀH``. The trigonometric solution of
    its characteristic cubic (``q = tr B/3``, ``p = ‖B − qI‖_F/√6``, ``r = det((B − qI)/p)/2``,
    ``λ = q + 2p cos(acos(r)/3 + 2πk/3)``) gives the eigenvalue farthest from the other two accurately
    (the largest for ``r ≥ 0``, the smallest otherwise: ``cos`` is flat where ``acos`` is not), but the
    other two only to ≈ √ε near a double root. So that one's eigenvector ``v`` is taken (the largest
    cross product of two rows of ``B − λI``) and the two others are those of ``B`` on ``v⊥`` (a 2×2
    symmetric problem, accurate to ε‖B‖): the middle one is the larger (``r ≥ 0``) or the smaller of them.
    Differentiable where the singular values are distinct: not at the goal ``H = I`` (three equal
    values) nor where two are equal (e.g. a translation along the target's normal).
    """
    if not bk.is_symbolic(H):
        return float(np.linalg.svd(np.asarray(H, float), compute_uv=False)[1])
    import casadi as ca

    B = H.T @ H
    q, p, r = _cubic(H)
    phi = ca.acos(r) / 3.0
    up = r >= 0
    lam = ca.if_else(up, q + 2.0 * p * ca.cos(phi), q + 2.0 * p * ca.cos(phi + 2.0 * np.pi / 3.0))
    C = B - lam * ca.SX.eye(3)
    rows = [C[0, :].T, C[1, :].T, C[2, :].T]
    cands = [ca.cross(rows[0], rows[1]), ca.cross(rows[0], rows[2]), ca.cross(rows[1], rows[2])]
    norms = [ca.sumsqr(c) for c in cands]
    v = ca.if_else(norms[0] >= ca.fmax(norms[1], norms[2]), cands[0], ca.if_else(norms[1] >= norms[2], cands[1], cands[2]))
    v = v / ca.sqrt(ca.sumsqr(v) + _TINY)
    # an orthonormal basis of v⊥: from the axis least aligned with v
    a = ca.if_else(ca.fabs(v[0]) <= ca.fmin(ca.fabs(v[1]), ca.fabs(v[2])), ca.DM([1.0, 0.0, 0.0]),
                   ca.if_else(ca.fabs(v[1]) <= ca.fabs(v[2]), ca.DM([0.0, 1.0, 0.0]), ca.DM([0.0, 0.0, 1.0])))
    u1 = ca.cross(v, a)
    u1 = u1 / ca.sqrt(ca.sumsqr(u1))
    u2 = ca.cross(v, u1)
    b11, b12, b22 = ca.dot(u1, B @ u1), ca.dot(u1, B @ u2), ca.dot(u2, B @ u2)
    half = ca.sqrt(((b11 - b22) / 2.0) ** 2 + b12 ** 2)
    mid = ca.if_else(up, (b11 + b22) / 2.0 + half, (b11 + b22) / 2.0 - half)
    # three equal values (H = I at the goal, a pure rotation): p = 0, the deflation is 0/0
    return ca.if_else(p <= _EQUAL_SV * q, ca.sqrt(q), ca.sqrt(mid), True)


def measured_homography(G: Any, cRc_star: Any, ctc_star: Any, n_star: Any, d_star: float, m_star: Any) -> Any:
    """The Euclidean homography a camera measures from exact pixels of a planar target, as an expression.

    The true points obey ``m ∝ H m*`` with ``H = cRc* + ctc* n*ᵀ/d*`` (:mod:`toolkit.models.homography`);
    read with the estimated intrinsics, ``m̂ = G m`` with ``G = Â⁻¹A``, so ``m̂ ∝ G H G⁻¹ m̂*``: for exact,
    coplanar points this is what :func:`homography_dlt` returns (up to rounding), and it is scaled the same
    way (middle singular value 1, ``Σ_i e₃ᵀ H m̂*_i > 0``).

    Parameters
    ----------
    G : (3, 3)
        ``Â⁻¹ A`` [-] (identity with exact intrinsics).
    cRc_star, ctc_star : (3, 3), (3,)
        TRUE pose of *c** in *c* [-, m] (any backend).
    n_star, d_star : (3,), float
        TRUE plane of the target in *c** (``n*ᵀ c*P = d*``) [-, m].
    m_star : (N, 2)
        Measured desired normalised points ``m̂*`` [-] (the sign convention).
    """
    G = np.asarray(G, float)
    n = np.asarray(n_star, float).reshape(3, 1)
    if bk.is_symbolic(cRc_star, ctc_star):
        import casadi as ca

        t = ca.reshape(ctc_star, 3, 1)
        Hp = ca.DM(G) @ (cRc_star + (t / float(d_star)) @ ca.DM(n).T) @ ca.DM(np.linalg.inv(G))
    else:
        t = np.asarray(ctc_star, float).reshape(3, 1)
        Hp = G @ (np.asarray(cRc_star, float) + (t / float(d_star)) @ n.T) @ np.linalg.inv(G)
    Hp = Hp / middle_singular_value(Hp)
    ms = np.column_stack([np.asarray(m_star, float), np.ones(len(m_star))])
    side = sum(Hp[2, 0] * x + Hp[2, 1] * y + Hp[2, 2] for x, y, _ in ms)
    return Hp * _sign(side)


def select_solution_expr(solutions: list[HomographySolution], n_prior: Any, points_star: Any,
                         margin: float = VISIBILITY_MARGIN) -> HomographySolution:
    """:func:`select_solution` as an expression: the valid solution whose normal is closest to the prior.

    The choice is made by ``if_else`` (CasADi) on the same tests: every ``n*ᵀ m*_i ≥ margin`` and the
    largest ``n*ᵀ n_prior`` among the valid ones (the first solution if none is valid, as ``strict=False``).
    The pure-rotation branch of :func:`select_solution` is not needed: at ``t = 0`` the four rotations
    agree and the normal enters the features only through ``t n*ᵀ``.
    """
    import casadi as ca

    npr = np.asarray(n_prior, float).reshape(3)
    npr = npr / np.linalg.norm(npr)
    ms = np.column_stack([np.asarray(points_star, float), np.ones(len(points_star))])
    best = solutions[0]
    best_score = -np.inf
    for s in solutions:
        n = s.n_star
        vis = ca.mmin(ca.vertcat(*[n[0] * x + n[1] * y + n[2] * z for x, y, z in ms]))
        score = ca.if_else(vis >= margin, n[0] * npr[0] + n[1] * npr[1] + n[2] * npr[2], -1e9)
        better = score > best_score
        best = HomographySolution(ca.if_else(better, s.cRc_star, best.cRc_star, True),
                                  ca.if_else(better, s.t, best.t, True),
                                  ca.if_else(better, s.n_star, best.n_star, True))
        best_score = ca.if_else(better, score, best_score, True)
    return best


def features_25d_expr(H: Any, xy: Any, p_star: Any, ref_index: int, n_prior: Any) -> tuple[Any, Any, Any, Any]:
    """:func:`features_25d` from a homography expression: ``(x, y)``, ``log ρ``, ``θu`` of ``c*Rc``, conditioning.

    ``H`` from :func:`measured_homography` (CasADi), ``xy`` the measured current normalised coordinates of
    the reference point, ``p_star`` the measured desired points (N×2). The same formulas as
    :func:`features_25d` (decomposition, selection by the prior, ``ρ = e₃ᵀ(R + t n*ᵀ) m*``, ``θu``).

    The fourth output says how far the expression is from the sets where it has no reliable derivative
    (the derivative of a square root at 0, ``acos`` at ±1): ``min(|M_ii| / ‖S‖²_F, 1 − |r|)`` over the
    decomposition's minors ``M_ii`` (:func:`decompose_homography`) and the cubic of the scaling
    (:func:`middle_singular_value`; ``r = ±1`` at two equal singular values). It is 0 at the goal, and on
    these sets the measured features of a miscalibrated camera are in general not differentiable.
    """
    import casadi as ca

    sol = select_solution_expr(decompose_homography(H), n_prior, p_star)
    xs, ys = np.asarray(p_star, float)[int(ref_index)]
    m_star = ca.DM([xs, ys, 1.0])
    rho = (sol.cRc_star[2, :] + sol.t[2] * sol.n_star.T) @ m_star
    S = H.T @ H - ca.SX.eye(3)
    s2 = ca.sumsqr(S) + _TINY
    minors = [S[1, 2] ** 2 - S[1, 1] * S[2, 2], S[0, 2] ** 2 - S[0, 0] * S[2, 2], S[0, 1] ** 2 - S[0, 0] * S[1, 1]]
    cond = ca.fmin(ca.mmin(ca.vertcat(*[ca.fabs(m) for m in minors])) / s2, 1.0 - ca.fabs(_cubic(H)[2]))
    return xy, ca.log(rho), r2thetau(sol.cRc_star.T), cond
