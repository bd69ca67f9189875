"""Symbolic (sympy) derivations of the paper's models, for tests and documents.

Each function derives one model *from first principles* — not by restating
the closed form used in :mod:`toolkit.models.features`, :mod:`toolkit.models.geometry` or
:mod:`toolkit.models.contact` — and returns a :class:`Derivation`: the sympy
result, the symbols it is written in, the intermediate quantities worth
showing, and a LaTeX block for the design documents.

* :func:`point_interaction_matrix` — eq. (1)/(16): a static point ``P`` in the
  camera frame, camera twist ``[v; ω]``, ``Ṗ = −v − ω × P``, projection
  ``x = X/Z, y = Y/Z``; ``ṡ = L v`` with ``L`` the 2×6 matrix in ``x, y, Z``.
* :func:`twist_transformation` — eq. (2): differentiate the motion of a
  sensor frame rigidly attached to the moving end effector; ``v_s = W v_e``.
* :func:`force_condition` — eq. (25)-(27): ``τ = k n nᵀ δr``, ``C = B⁻¹ =
  I/b``, ``M = (k/b) n nᵀ``, its eigenvalues ``{k/b, 0, 0}`` and rank 1.
* :func:`multipoint_stiffness` — the multi-point contact of the full wrench:
  ``K`` is the Hessian of the elastic energy
  ``U = ½ Σ_j k_j (n_jᵀ(δp + δθ × p_j))²``; it equals
  ``Σ_j k_j G_j n_j n_jᵀ G_jᵀ`` with ``G_j = [I; [p_j]×]``.

Conventions are those of :mod:`toolkit.models.geometry`: twists ``[v; ω]`` (linear
first), wrenches ``[f; τ]``, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Examples
--------
>>> d = point_interaction_matrix()
>>> d.result.shape
(2, 6)
>>> d.result[0, 0]
-1/Z
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from toolkit.errors import InputError

__all__ = [
    "Derivation",
    "force_condition",
    "multipoint_stiffness",
    "point_interaction_matrix",
    "rpy_matrix",
    "skew",
    "twist_transformation",
]


@dataclass(frozen=True)
class Derivation:
    """The outcome of one symbolic derivation.

    Attributes
    ----------
    name : str
        Short name of the model.
    equation : str
        The paper's equation number(s), e.g. ``"(16)"``.
    result : sympy.Matrix
        The derived matrix.
    symbols : dict name → sympy.Symbol (or tuple of symbols)
        The free symbols, by the names used in the docstring.
    steps : dict name → sympy object
        Intermediate results worth showing (e.g. ``Pdot``, ``eigenvalues``).
    latex : str
        A LaTeX ``align`` block stating the derivation and its result.
    """

    name: str
    equation: str
    result: sp.Matrix
    symbols: dict[str, Any] = field(default_factory=dict)
    steps: dict[str, Any] = field(default_factory=dict)
    latex: str = ""


def skew(p: Any) -> sp.Matrix:
    """``[p]×`` (3×3 sympy matrix) with ``[p]× q = p × q``."""
    x, y, z = p[0], p[1], p[2]
    return sp.Matrix([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def _vee(S: sp.Matrix) -> sp.Matrix:
    """Inverse of :func:`skew` (reads the skew-symmetric part's entries)."""
    return sp.Matrix([(S[2, 1] - S[1, 2]) / 2, (S[0, 2] - S[2, 0]) / 2, (S[1, 0] - S[0, 1]) / 2])


def rpy_matrix(roll: Any, pitch: Any, yaw: Any) -> sp.Matrix:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` as a sympy matrix (angles in rad)."""
    cr, sr = sp.cos(roll), sp.sin(roll)
    cp, spi = sp.cos(pitch), sp.sin(pitch)
    cy, sy = sp.cos(yaw), sp.sin(yaw)
    Rx = sp.Matrix([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = sp.Matrix([[cp, 0, spi], [0, 1, 0], [-spi, 0, cp]])
    Rz = sp.Matrix([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz * Ry * Rx


def point_interaction_matrix() -> Derivation:
    """Derive the point interaction matrix ``L(x, y, Z)`` (eq. 1, 16).

    A point ``P = (X, Y, Z)`` static in the world, expressed in the frame of
    a camera moving with twist ``[v; ω]`` (camera frame), moves as
    ``Ṗ = −v − ω × P``. Its normalized projection is ``s = (X/Z, Y/Z)``, so

    ``ṡ = ∂s/∂P · Ṗ = L [v; ω]``

    and ``L`` is the Jacobian of ``ṡ`` with respect to ``[v; ω]``, rewritten
    in the image coordinates by substituting ``X = xZ``, ``Y = yZ``.

    Returns
    -------
    Derivation
        ``result`` is the 2×6 matrix in the symbols ``x, y, Z``
        (``Z > 0`` [m]); ``steps`` holds ``P``, ``Pdot``, ``sdot``.
    """
    X, Y = sp.symbols("X Y", real=True)
    Z = sp.symbols("Z", positive=True)
    x, y = sp.symbols("x y", real=True)
    v = sp.Matrix(sp.symbols("v_x v_y v_z", real=True))
    w = sp.Matrix(sp.symbols("omega_x omega_y omega_z", real=True))
    P = sp.Matrix([X, Y, Z])
    Pdot = -v - w.cross(P)
    s = sp.Matrix([X / Z, Y / Z])
    sdot = s.jacobian(P) * Pdot
    twist = sp.Matrix.vstack(v, w)
    L = sdot.jacobian(twist).subs({X: x * Z, Y: y * Z}).applyfunc(sp.simplify)
    latex = (
        "\\begin{align}\n"
        "\\dot{\\mathbf P} &= -\\mathbf v - \\boldsymbol\\omega \\times \\mathbf P, \\qquad "
        "x = X/Z,\\; y = Y/Z, \\\\\n"
        "\\dot{\\mathbf s} &= \\frac{\\partial \\mathbf s}{\\partial \\mathbf P}\\,\\dot{\\mathbf P}"
        " = \\mathbf L(x, y, Z) \\begin{bmatrix}\\mathbf v\\\\ \\boldsymbol\\omega\\end{bmatrix}, \\qquad "
        f"\\mathbf L = {sp.latex(L)} \\tag{{16}}\n"
        "\\end{align}"
    )
    return Derivation(
        name="point interaction matrix",
        equation="(1), (16)",
        result=L,
        symbols={"x": x, "y": y, "Z": Z, "v": tuple(v), "omega": tuple(w)},
        steps={"P": P, "Pdot": Pdot, "sdot": sdot},
        latex=latex,
    )


def twist_transformation() -> Derivation:
    """Derive the twist transformation ``W`` (eq. 2) from a moving rigid frame.

    The end effector *e* moves with a constant body twist ``[v; ω]``
    (expressed in *e*), starting (without loss of generality, body twists
    are left-invariant) at the identity:

    ``R_e(t) = exp(t[ω]×)`` (Rodrigues), ``p_e(t) = V(t) v`` with
    ``V(t) = t I + (1 − cos θt)/θ² [ω]× + (θt − sin θt)/θ³ [ω]×²``, ``θ = ‖ω‖``.

    The sensor *s* is rigidly attached: ``R_s = R_e eRs``, ``p_s = p_e + R_e ets``
    with ``eRs = Rz(c) Ry(b) Rx(a)`` and ``ets = (t_x, t_y, t_z)``. Its body
    twist at ``t = 0`` is ``ω_s = vee(R_sᵀ Ṙ_s)``, ``v_s = R_sᵀ ṗ_s``, and
    ``W = ∂[v_s; ω_s]/∂[v; ω]``.

    Returns
    -------
    Derivation
        ``result`` is the 6×6 ``W`` in ``roll, pitch, yaw`` [rad] and
        ``t_x, t_y, t_z`` [m]; ``steps["closed_form"]`` is
        ``[[sRe, −sRe [ets]×], [0, sRe]]`` and ``steps["residual"]`` the
        simplified difference (the zero matrix).
    """
    t = sp.symbols("t", real=True)
    roll, pitch, yaw = sp.symbols("roll pitch yaw", real=True)
    tvec = sp.Matrix(sp.symbols("t_x t_y t_z", real=True))
    v = sp.Matrix(sp.symbols("v_x v_y v_z", real=True))
    w = sp.Matrix(sp.symbols("omega_x omega_y omega_z", real=True))
    th = sp.sqrt(w.dot(w))
    K = skew(w)
    I3 = sp.eye(3)
    R_e = I3 + sp.sin(th * t) / th * K + (1 - sp.cos(th * t)) / th**2 * (K * K)
    p_e = (t * I3 + (1 - sp.cos(th * t)) / th**2 * K + (th * t - sp.sin(th * t)) / th**3 * (K * K)) * v
    eRs = rpy_matrix(roll, pitch, yaw)
    R_s = R_e * eRs
    p_s = p_e + R_e * tvec
    at0 = {t: 0}
    Rs0 = R_s.subs(at0)
    Rs_dot0 = R_s.diff(t).subs(at0)
    ps_dot0 = p_s.diff(t).subs(at0)
    w_s = _vee(Rs0.T * Rs_dot0)
    v_s = Rs0.T * ps_dot0
    twist = sp.Matrix.vstack(v, w)
    W = sp.Matrix.vstack(v_s, w_s).jacobian(twist).applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
    sRe = eRs.T
    closed = sp.Matrix(sp.BlockMatrix([[sRe, -sRe * skew(tvec)], [sp.zeros(3), sRe]]))
    residual = (W - closed).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
    latex = (
        "\\begin{align}\n"
        "\\mathbf R_s &= \\mathbf R_e\\,{}^e\\mathbf R_s, \\quad \\mathbf p_s = \\mathbf p_e + \\mathbf R_e\\,{}^e\\mathbf t_s, \\quad "
        "\\dot{\\mathbf R}_e = \\mathbf R_e[\\boldsymbol\\omega]_\\times,\\; \\dot{\\mathbf p}_e = \\mathbf R_e \\mathbf v, \\\\\n"
        "\\boldsymbol\\omega_s &= (\\mathbf R_s^T\\dot{\\mathbf R}_s)^\\vee = {}^s\\mathbf R_e\\,\\boldsymbol\\omega, \\quad "
        "\\mathbf v_s = \\mathbf R_s^T\\dot{\\mathbf p}_s = {}^s\\mathbf R_e(\\mathbf v + \\boldsymbol\\omega\\times{}^e\\mathbf t_s), \\\\\n"
        "\\mathbf W &= \\begin{bmatrix} {}^s\\mathbf R_e & -{}^s\\mathbf R_e[{}^e\\mathbf t_s]_\\times \\\\ "
        "\\mathbf 0 & {}^s\\mathbf R_e \\end{bmatrix}, \\qquad \\mathbf v_s = \\mathbf W \\mathbf v_e \\tag{2}\n"
        "\\end{align}"
    )
    return Derivation(
        name="twist transformation",
        equation="(2)",
        result=W,
        symbols={"roll": roll, "pitch": pitch, "yaw": yaw, "t": tuple(tvec), "v": tuple(v), "omega": tuple(w)},
        steps={"closed_form": closed, "residual": residual, "v_s": v_s, "omega_s": w_s},
        latex=latex,
    )


def force_condition() -> Derivation:
    """Derive the force-subsystem condition (eq. 25-27) from the contact model.

    A frictionless elastic point contact of stiffness ``k`` [N/m] and normal
    ``n = (n_x, n_y, n_z)`` exerts ``τ = k n nᵀ δr`` for a small displacement
    ``δr`` (linear forces only, eq. 25). With the pure damper ``B = b I``
    [N·s/m] and ``C = B⁻¹ = I/b`` (eq. 26),

    ``M = B⁻¹ ∂τ/∂r = (k/b) n nᵀ`` (eq. 27).

    Its characteristic polynomial factors as ``−λ² (λ − (k/b) nᵀn)``; with the
    unit-normal constraint ``nᵀn = 1`` the eigenvalues are ``{k/b, 0, 0}``:
    positive *semi*-definite of rank 1 (``xᵀMx = (k/b)(nᵀx)² ≥ 0``, zero for
    every ``x ⊥ n``).

    Returns
    -------
    Derivation
        ``result`` is ``M`` (3×3 in ``k, b, n_x, n_y, n_z``; entries in s⁻¹);
        ``steps`` holds ``dtau_dr``, ``charpoly`` (factored), ``eigenvalues``
        (dict value → multiplicity, with ``nᵀn = 1``), ``rank`` and
        ``quadratic_form`` (``xᵀMx`` factored).
    """
    k, b = sp.symbols("k b", positive=True)
    n = sp.Matrix(sp.symbols("n_x n_y n_z", real=True))
    dr = sp.Matrix(sp.symbols("delta_r_x delta_r_y delta_r_z", real=True))
    tau = k * n * (n.T * dr)
    dtau_dr = tau.jacobian(dr)
    C = sp.eye(3) / b
    M = C * dtau_dr
    lam = sp.Symbol("lambda")
    charpoly = sp.factor((M - lam * sp.eye(3)).det())
    unit = {n[2] ** 2: 1 - n[0] ** 2 - n[1] ** 2}
    roots = sp.roots(sp.Poly(sp.expand(charpoly).subs(unit), lam))
    eigenvalues = {sp.simplify(r): m for r, m in roots.items()}
    rank = M.rank()
    x = sp.Matrix(sp.symbols("x_1 x_2 x_3", real=True))
    quad = sp.factor((x.T * M * x)[0, 0])
    latex = (
        "\\begin{align}\n"
        "\\boldsymbol\\tau &= k\\,\\mathbf n\\mathbf n^T\\delta\\mathbf r, \\quad "
        "\\frac{\\partial\\boldsymbol\\tau}{\\partial\\mathbf r} = k\\,\\mathbf n\\mathbf n^T \\tag{25}\\\\\n"
        "\\mathbf C &= \\mathbf B^{-1} = \\tfrac1b\\mathbf I_3, \\quad "
        "\\mathbf M = \\mathbf B^{-1}\\frac{\\partial\\boldsymbol\\tau}{\\partial\\mathbf r} = \\frac{k}{b}\\,\\mathbf n\\mathbf n^T \\tag{27}\\\\\n"
        f"\\det(\\mathbf M - \\lambda\\mathbf I) &= {sp.latex(charpoly)}, \\quad "
        "\\operatorname{eig}\\mathbf M = \\{\\tfrac{k}{b}, 0, 0\\}\\ (\\mathbf n^T\\mathbf n = 1), \\quad "
        f"\\operatorname{{rank}}\\mathbf M = {rank}, \\quad "
        "\\mathbf x^T\\mathbf M\\mathbf x = \\tfrac{k}{b}(\\mathbf n^T\\mathbf x)^2 \\ge 0\n"
        "\\end{align}"
    )
    return Derivation(
        name="force condition",
        equation="(25), (26), (27)",
        result=M,
        symbols={"k": k, "b": b, "n": tuple(n)},
        steps={"dtau_dr": dtau_dr, "charpoly": charpoly, "eigenvalues": eigenvalues, "rank": rank,
               "quadratic_form": quad},
        latex=latex,
    )


def multipoint_stiffness(n_points: int = 2) -> Derivation:
    """Derive the multi-point contact stiffness ``K`` (6×6, eq. 24 generalised).

    Contact point ``j`` (position ``p_j`` [m] in the sensor frame, unit normal
    ``n_j``, stiffness ``k_j`` [N/m]) moves by ``δp + δθ × p_j`` under the
    small sensor displacement ``r = [δp; δθ]``. The elastic energy is

    ``U = ½ Σ_j k_j (n_jᵀ(δp + δθ × p_j))²``,

    the contact wrench ``τ = ∂U/∂r`` and ``K = ∂τ/∂r = ∂²U/∂r²``. The result
    is compared with ``Σ_j k_j G_j n_j n_jᵀ G_jᵀ``, ``G_j = [I; [p_j]×]``.

    Parameters
    ----------
    n_points : int
        Number of contact points ``J`` (≥ 1).

    Returns
    -------
    Derivation
        ``result`` is the Hessian ``K``; ``symbols`` holds ``k`` (J
        stiffnesses), ``n`` and ``p`` (J triples each) and ``r`` (6);
        ``steps`` holds ``U``, ``tau`` (the wrench ``K r``), ``closed_form``
        and ``residual`` (the zero matrix).
    """
    if n_points < 1:
        raise InputError(f"n_points must be ≥ 1, got {n_points}")
    dp = sp.Matrix(sp.symbols("delta_p_x delta_p_y delta_p_z", real=True))
    dth = sp.Matrix(sp.symbols("delta_theta_x delta_theta_y delta_theta_z", real=True))
    r = sp.Matrix.vstack(dp, dth)
    ks, ns, ps = [], [], []
    U = sp.Integer(0)
    closed = sp.zeros(6, 6)
    for j in range(1, n_points + 1):
        kj = sp.Symbol(f"k_{j}", positive=True)
        nj = sp.Matrix(sp.symbols(f"n_{j}x n_{j}y n_{j}z", real=True))
        pj = sp.Matrix(sp.symbols(f"p_{j}x p_{j}y p_{j}z", real=True))
        ks.append(kj)
        ns.append(tuple(nj))
        ps.append(tuple(pj))
        U += sp.Rational(1, 2) * kj * (nj.dot(dp + dth.cross(pj))) ** 2
        G = sp.Matrix.vstack(sp.eye(3), skew(pj))
        closed += kj * (G * nj) * (G * nj).T
    tau = sp.Matrix([U]).jacobian(r).T
    K = sp.hessian(U, list(r)).applyfunc(sp.expand)
    residual = (K - closed).applyfunc(sp.expand)
    latex = (
        "\\begin{align}\n"
        "U &= \\tfrac12\\sum_j k_j\\big(\\mathbf n_j^T(\\delta\\mathbf p + \\delta\\boldsymbol\\theta\\times\\mathbf p_j)\\big)^2, \\quad "
        "\\boldsymbol\\tau = \\frac{\\partial U}{\\partial \\mathbf r}, \\\\\n"
        "\\mathbf K &= \\frac{\\partial\\boldsymbol\\tau}{\\partial\\mathbf r} = \\frac{\\partial^2 U}{\\partial\\mathbf r^2}"
        " = \\sum_j k_j\\,\\mathbf G_j\\mathbf n_j\\mathbf n_j^T\\mathbf G_j^T, \\quad "
        "\\mathbf G_j = \\begin{bmatrix}\\mathbf I_3\\\\ [\\mathbf p_j]_\\times\\end{bmatrix} \\tag{24}\n"
        "\\end{align}"
    )
    return Derivation(
        name="multi-point contact stiffness",
        equation="(24), (25)",
        result=K,
        symbols={"k": tuple(ks), "n": tuple(ns), "p": tuple(ps), "r": tuple(r)},
        steps={"U": U, "tau": tau, "closed_form": closed, "residual": residual},
        latex=latex,
    )
