"""Every margin backend agrees with the reference evaluation (System.evaluate + toolkit.paper.positivity)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import ortho_group

from toolkit import errors
from toolkit.analysis.sweeps import AGREE_TOL, evaluate_margins, get_evaluator
from toolkit.native import codegen
from toolkit.paper import positivity as conditions
from toolkit.spec.system_file import load_system

#: exact-arithmetic agreement of the compiled eigen solvers on well-conditioned matrices
EIG_TOL = 1e-12
#: max |M − M_svd| of the residual model (measured 1.8e-12 on the default system; the reference itself: 3.7e-12)
RESIDUAL_M_TOL = 1e-11


@pytest.fixture(scope="module")
def system():
    return load_system()


@pytest.fixture(scope="module")
def reference(system):
    """Reference margins at random points of the whole error box (and 1.5× beyond it)."""
    rng = np.random.default_rng(7)
    th = np.vstack([system.box.sample(1500, "random", 11), system.box.scaled(1.5).sample(500, "random", 12),
                    system.box.nominal()[None, :]])
    rng.shuffle(th)
    Ms = system.evaluate(th)
    ref = {n: {"lambda_min_sym": conditions.lambda_min_sym(M), "min_real_eig": conditions.min_real_eig(M)}
           for n, M in Ms.items()}
    return th, ref


@pytest.mark.parametrize("backend", ["compiled", "compiled-exact", "casadi", "numpy"])
def test_backend_agrees_with_reference_eq13_eq12(system, reference, backend):
    th, ref = reference
    got = evaluate_margins(system, th, backend=backend)
    assert set(got) == set(system.output_names)
    for n in system.output_names:
        for q in ("lambda_min_sym", "min_real_eig"):
            err = np.abs(got[n][q] - ref[n][q]).max()
            assert err <= AGREE_TOL, (backend, n, q, err)


def _targets():
    """(isa, extra flags) of every build this machine can execute: each x86-64 level, native, and every width
    forced on native (W = 8 without AVX-512 is the generic lane code; W = 1 the scalar path of a compiler
    target without vectors)."""
    out = [(isa, ()) for isa in codegen.executable_isas()]
    return out + [("native", (f"-DTASKFN_W={w}",)) for w in (8, 2, 1)]


@pytest.mark.parametrize("variant", ["fast", "exact"])
@pytest.mark.parametrize("isa,extra", _targets(), ids=lambda v: "-".join(v) if isinstance(v, tuple) else str(v))
def test_every_isa_and_width_agrees_with_reference_eq13_eq12(system, reference, variant, isa, extra, tmp_path):
    """The kernels' lane logic at the width each target gets (8/4/2/1 doubles) gives the reference margins."""
    th, ref = reference
    opts = dict(codegen.VARIANTS[variant])
    opts["flags"] = (*codegen.isa_flags(opts["flags"], isa), *extra)
    lib = codegen.compile_margins(system, cache=tmp_path, **opts)
    want = int(extra[0].split("=")[1]) if extra else codegen.ISA_LEVELS.get(isa, (0, None))[1]
    if want is not None:
        assert lib.lanes == want
    n = 777   # not a multiple of any width: the partial last block is exercised too
    res = lib.evaluate(th[:n])
    for k, name in enumerate(system.output_names):
        for q, got in (("lambda_min_sym", res.lambda_min_sym), ("min_real_eig", res.min_real_eig)):
            err = np.abs(got[:, k] - ref[name][q][:n]).max()
            assert err <= AGREE_TOL, (isa, extra, variant, name, q, err)


@pytest.mark.parametrize("isa", list(codegen.ISA_LEVELS))
def test_every_isa_level_compiles_even_where_it_cannot_run(system, isa, tmp_path):
    """The intrinsics of each level (AVX-512 gathers, AVX2 gathers, libmvec's widths) build on any x86-64 machine."""
    cc = codegen.find_compiler()
    if cc is None or codegen.platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip("needs an x86-64 C compiler")
    opts = codegen.VARIANTS["fast"]
    F = codegen.cse_function(codegen.residual_function(system))
    src = codegen.generate_source(F, False, True, rank1=codegen.rank_one_outputs(system, F),
                                  combos=codegen.combination_outputs(system))
    (tmp_path / "m.c").write_text(src)
    # libmvec's width, no fallback; -z defs: every symbol (e.g. _ZGVdN4v_sin) must resolve at link time
    flags = [*codegen.isa_flags(opts["flags"], isa), "-DTASKFN_MVEC", "-lmvec", "-Wl,-z,defs"]
    assert codegen._try_compile(cc, tmp_path / "m.c", tmp_path / "lib.so", flags) is None
    assert (tmp_path / "lib.so").stat().st_size > 0


def test_isa_levels_and_support(monkeypatch):
    assert codegen.isa_flags(codegen.DEFAULT_FLAGS, "native") == codegen.DEFAULT_FLAGS
    f = codegen.isa_flags(codegen.DEFAULT_FLAGS, "x86-64-v3")
    assert "-march=native" not in f and "-march=x86-64-v3" in f and "-O3" in f
    monkeypatch.setattr(codegen.platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(codegen, "cpu_flags", lambda: frozenset(codegen.ISA_LEVELS["x86-64-v3"][0]))
    assert codegen.isa_support("x86-64-v3") is None and codegen.isa_support("native") is None
    assert "avx512f" in codegen.isa_support("x86-64-v4")
    assert codegen.executable_isas() == ("native", "x86-64-v2", "x86-64-v3")
    monkeypatch.setattr(codegen.platform, "machine", lambda: "aarch64")
    assert codegen.executable_isas() == ("native",)
    with pytest.raises(errors.InputError, match="isa must be one of"):
        codegen.isa_support("avx9")


def test_loop_baseline_agrees_with_reference(system, reference):
    th, ref = reference
    got = evaluate_margins(system, th[:40], backend="loop")
    for n in system.output_names:
        for q in ("lambda_min_sym", "min_real_eig"):
            assert np.abs(got[n][q] - ref[n][q][:40]).max() <= AGREE_TOL


def test_compiled_matrices_are_the_reference_bit_for_bit(system, reference):
    """Default compiled code performs the CasADi VM's arithmetic exactly (no FMA, no CSE)."""
    th, _ = reference
    lib = codegen.compile_margins(system)
    Ms = lib.evaluate(th[:500], matrices=True).matrices
    ref = system.evaluate(th[:500])
    for k, n in enumerate(system.output_names):
        np.testing.assert_array_equal(Ms[:, k], ref[n])


def test_residual_model_is_closer_to_svd_than_the_reference_eq15(system, reference):
    """The compiled backend's model M = Ŵ⁻¹(I + L̂⁺Δ)W (eq. 15, algebraically exact) vs an SVD pseudo-inverse.

    Independent evaluation: ``System.matrices`` on numbers uses numpy's SVD
    ``pinv`` (rounding ~cond(L̂)·ε); the reference (normal equations,
    ~cond(L̂)²·ε) and the compiled fast model (CSE, FMA) are compared to it.
    """
    th, _ = reference
    th = th[:300]
    names = system.output_names
    svd = np.array([[np.asarray(system.matrices(t)[n], float) for n in names] for t in th])
    ref = system.evaluate(th)
    ref = np.stack([ref[n] for n in names], 1)
    lib = codegen.compile_variant(system, "fast")
    Ms = lib.evaluate(th, matrices=True).matrices
    err_fast = np.abs(Ms - svd).max()
    err_ref = np.abs(ref - svd).max()
    assert err_fast <= RESIDUAL_M_TOL, err_fast
    assert err_fast <= err_ref, (err_fast, err_ref)


def test_residual_function_equals_the_model_at_nominal_and_off_nominal(system):
    """residual_function has the same outputs as system.function (to rounding) at θ = 0 and at box corners."""
    F = codegen.residual_function(system)
    assert [F.name_out(k) for k in range(F.n_out())] == [system.function.name_out(k) for k in range(F.n_out())]
    pts = [system.box.nominal(), system.box.sample(1, "random", 5)[0], 1.5 * system.box.sample(1, "random", 6)[0]]
    for t in pts:
        a, b = F(t), system.function(t)
        for x, y in zip(a, b):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=AGREE_TOL)


def _known_spectra(rng, n=300, repeated=False):
    """V D V⁻¹ with D in real block-diagonal form (2 complex pairs + 2 reals), V well conditioned.

    ``repeated``: the two real eigenvalues are equal and the two complex pairs
    share their real part (exact multiplicities, as at structured grid points).
    """
    mats, want = [], []
    for _ in range(n):
        a = rng.uniform(-2, 3, 4)
        b = rng.uniform(0.01, 2, 2)
        if repeated:
            a[3] = a[2]
            a[1] = a[0]
        D = np.zeros((6, 6))
        D[0:2, 0:2] = [[a[0], b[0]], [-b[0], a[0]]]
        D[2:4, 2:4] = [[a[1], b[1]], [-b[1], a[1]]]
        D[4, 4], D[5, 5] = a[2], a[3]
        V = ortho_group.rvs(6, random_state=rng) @ np.diag(rng.uniform(0.5, 2, 6)) @ ortho_group.rvs(6, random_state=rng)
        mats.append(V @ D @ np.linalg.inv(V))
        want.append(min(a))
    return np.array(mats), np.array(want)


def test_compiled_eigen_solvers_on_known_spectra(system):
    """λ_min(sym) vs LAPACK eigvalsh; min Re eig of V diag V⁻¹ with chosen (complex) eigenvalues."""
    lib = codegen.compile_margins(system)
    rng = np.random.default_rng(3)
    mats, want = _known_spectra(rng)
    res = lib.eig(mats)
    lm, mr = res.lambda_min_sym, res.min_real_eig
    np.testing.assert_allclose(mr, want, atol=1e-10)
    np.testing.assert_allclose(lm, conditions.lambda_min_sym(mats), atol=EIG_TOL * np.abs(mats).max())
    # clustered / repeated eigenvalues: identity, rank-1, scaled identity + tiny perturbation
    u, v = rng.normal(size=6), rng.normal(size=6)
    special = np.array([np.eye(6), np.outer(u, v), 0.5 * np.eye(6) + 1e-9 * rng.normal(size=(6, 6)), np.zeros((6, 6))])
    res = lib.eig(special)
    lm, mr = res.lambda_min_sym, res.min_real_eig
    np.testing.assert_allclose(lm, conditions.lambda_min_sym(special), atol=1e-12)
    np.testing.assert_allclose(mr, conditions.min_real_eig(special), atol=1e-9)


@pytest.mark.parametrize("repeated", [False, True])
def test_charpoly_min_re_eig_on_known_spectra_eq12(system, repeated):
    """The sweeps' min Re eig (characteristic polynomial, Laguerre, Routh-Hurwitz
    certificate, QR for what it cannot certify) against chosen spectra."""
    lib = codegen.compile_margins(system)
    rng = np.random.default_rng(5 + repeated)
    mats, want = _known_spectra(rng, repeated=repeated)
    res = lib.eig(mats, method="charpoly")
    lm, mr = res.lambda_min_sym, res.min_real_eig
    np.testing.assert_allclose(mr, want, atol=1e-10)
    np.testing.assert_allclose(lm, conditions.lambda_min_sym(mats), atol=EIG_TOL * np.abs(mats).max())
    u, v = rng.normal(size=6), rng.normal(size=6)
    special = np.array([np.eye(6), np.outer(u, v), 0.5 * np.eye(6) + 1e-9 * rng.normal(size=(6, 6)), np.zeros((6, 6)),
                        np.diag([1.0, 1.0, 2.0, 2.0, 3.0, 3.0])])
    res = lib.eig(special, method="charpoly")
    lm, mr = res.lambda_min_sym, res.min_real_eig
    np.testing.assert_allclose(lm, conditions.lambda_min_sym(special), atol=1e-12)
    np.testing.assert_allclose(mr, conditions.min_real_eig(special), atol=1e-9)


def test_point_contact_outputs_are_rank_one_eq25_eq26(system):
    """A point contact makes M_f = u vᵀ: eig = {tr M, 0 ×5}, λ_min(sym) = (tr M − ‖M‖_F)/2."""
    k = system.output_names.index("wrist")
    assert codegen.rank_one_outputs(system) == (k,)
    th = system.box.sample(400, "random", 21)
    M = system.evaluate(th)["wrist"]
    tr = np.trace(M, axis1=1, axis2=2)
    fro = np.linalg.norm(M, axis=(1, 2))
    np.testing.assert_allclose(conditions.lambda_min_sym(M), 0.5 * (tr - fro), atol=1e-10)
    np.testing.assert_allclose(conditions.min_real_eig(M), np.minimum(tr, 0.0), atol=1e-10)
    res = codegen.compile_variant(system, "fast").evaluate(th)
    lm, mr = res.lambda_min_sym, res.min_real_eig
    np.testing.assert_allclose(lm[:, k], 0.5 * (tr - fro), atol=1e-10)
    np.testing.assert_allclose(mr[:, k], np.minimum(tr, 0.0), atol=1e-10)


def test_structured_grid_with_repeated_eigenvalues_agrees(system):
    """A hand-eye rotation grid (other errors 0) gives camera matrices with exactly
    repeated eigenvalues, where the characteristic polynomial is ill-conditioned:
    the certificate rejects those lanes and the QR computes them."""
    from toolkit.analysis.sweeps.designs import grid_design

    th = grid_design(["left.handeye_yaw_deg", "left.handeye_pitch_deg"], [23, 19]).points(system.box)
    Ms = system.evaluate(th)
    got = evaluate_margins(system, th, backend="compiled")
    qr = codegen.compile_variant(system, "fast").evaluate(th, min_re_method="qr-lanes").min_real_eig
    for k, n in enumerate(system.output_names):
        ref = conditions.min_real_eig(Ms[n])
        assert np.abs(got[n]["min_real_eig"] - ref).max() <= AGREE_TOL, n
        assert np.abs(qr[:, k] - ref).max() <= AGREE_TOL, n
        assert np.abs(got[n]["lambda_min_sym"] - conditions.lambda_min_sym(Ms[n])).max() <= AGREE_TOL, n


def test_compiled_library_is_cached(system, tmp_path):
    lib1 = codegen.compile_margins(system, cache=tmp_path)
    st = lib1.path.stat()
    lib2 = codegen.compile_margins(system, cache=tmp_path)
    assert lib2.path == lib1.path
    assert lib2.path.stat().st_mtime_ns == st.st_mtime_ns  # not rebuilt
    assert len(list(tmp_path.glob("*.so"))) == 1
    lib3 = codegen.compile_margins(system, cache=tmp_path, flags=(*codegen.DEFAULT_FLAGS, "-DTASKFN_TEST_FLAG"))
    assert lib3.path != lib1.path  # the flags are part of the key


def test_auto_falls_back_without_compiler(system, monkeypatch, reference):
    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    notes = []
    ev = get_evaluator(system, "auto", notice=notes.append)
    assert ev.backend == "casadi"
    assert len(notes) == 1 and "no C compiler" in notes[0] and "\n" not in notes[0]
    th, ref = reference
    got = ev(th[:100])
    k = system.output_names.index("cover")
    assert np.abs(got["lambda_min_sym"][:, k] - ref["cover"]["lambda_min_sym"][:100]).max() <= AGREE_TOL


def test_unknown_backend_and_quantity_are_user_errors(system):
    from toolkit.errors import TaskfnError

    with pytest.raises(TaskfnError, match="backend"):
        get_evaluator(system, "gpu")
    with pytest.raises(TaskfnError, match="quantities"):
        get_evaluator(system, "numpy", ["trace"])
    with pytest.raises(TaskfnError, match="thetas"):
        evaluate_margins(system, np.zeros((3, 2)), backend="numpy")


def _assert_compiled_agrees(system, th):
    """The compiled backend's margins of every output agree with the reference at θ."""
    Ms = system.evaluate(th)
    got = evaluate_margins(system, th, backend="compiled")
    for n in system.output_names:
        assert np.abs(got[n]["min_real_eig"] - conditions.min_real_eig(Ms[n])).max() <= AGREE_TOL, n
        assert np.abs(got[n]["lambda_min_sym"] - conditions.lambda_min_sym(Ms[n])).max() <= AGREE_TOL, n


def test_multi_point_contact_takes_the_general_path(tmp_path):
    """Three contact points (K of rank 3, eq. 24): no rank-1 shortcut; the wrist's
    threefold zero eigenvalue is rejected by the certificate and computed by the QR.
    Five general outputs: an odd count, so the last Hessenberg reduction (they
    run in pairs) is the one-matrix one."""
    import tomllib

    from toolkit.spec.system_file import default_system_path, parse_system

    doc = tomllib.loads(default_system_path().read_text())
    doc["force_sensors"]["wrist"]["contact"] = {"model": "multi-point", "friction": 0.3, "points": [
        {"position_mm": [10.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "stiffness_N_per_m": 1e5},
        {"position_mm": [-5.0, 8.66, 0.0], "normal": [0.0, 0.0, 1.0], "stiffness_N_per_m": 1e5},
        {"position_mm": [-5.0, -8.66, 0.0], "normal": [0.0, 0.0, 1.0], "stiffness_N_per_m": 1e5}]}
    system = parse_system(doc, "multi-point.toml")
    assert codegen.rank_one_outputs(system) == ()
    plan = codegen.output_plan(len(system.output_names), (), codegen.combination_outputs(system))
    assert len(plan.general) == 5
    _assert_compiled_agrees(system, np.vstack([system.box.sample(300, "random", 3),
                                               system.box.scaled(1.5).sample(100, "random", 4)]))


def test_combinations_start_from_weyls_bound_eq14(system):
    """λ_min of a combination M = Σ κ_i M_i (eq. 14) starts from Weyl's bound
    Σ κ_i λ_min(sym M_i): it is a lower bound (checked here independently with
    numpy's eigvalsh), and the default system's combinations are recognised."""
    names = system.output_names
    combos = dict(codegen.combination_outputs(system))
    assert set(combos) == {names.index("cover"), names.index("insertion")}
    th = system.box.sample(400, "random", 21)
    Ms = system.evaluate(th)
    lam = {n: conditions.lambda_min_sym(Ms[n]) for n in names}
    for k, parts in combos.items():
        bound = sum(w * lam[names[i]] for i, w in parts)
        assert np.all(bound <= lam[names[k]] + 1e-12), names[k]
        np.testing.assert_allclose(sum(w * Ms[names[i]] for i, w in parts), Ms[names[k]], atol=1e-12)


def test_many_combinations_and_extreme_weights_agree(tmp_path):
    """Seven combinations (nine general outputs: two min Re eig calls per block, 8
    matrices interleaved, more lanes in the pool), with weights 1/0 and 0.99/0.01
    where Weyl's start is exact or nearly so. Random points against the
    reference; a grid over both cameras' hand-eye errors (nearly coincident
    complex pairs, the pool and the QR lanes) against numpy's eigenvalues of
    the compiled matrices themselves: there a rounding difference of ~1e-13
    between the compiled and the reference M moves min Re eig by up to ~1e-7
    (the square root of the perturbation near a double eigenvalue), which is
    the model's conditioning, not the solver's."""
    import tomllib

    from toolkit.analysis.sweeps.designs import grid_design
    from toolkit.spec.system_file import default_system_path, parse_system

    doc = tomllib.loads(default_system_path().read_text())
    doc["combinations"].update({
        "left_only": {"left": 1.0, "right": 0.0},
        "mostly_right": {"left": 0.01, "right": 0.99},
        "three": {"left": 0.3, "right": 0.3, "wrist": 0.4},
        "force_heavy": {"right": 0.1, "wrist": 0.9},
        "tilted": {"left": 0.7, "wrist": 0.3}})
    system = parse_system(doc, "many-combinations.toml")
    assert len(system.output_names) == 10 and len(codegen.combination_outputs(system)) == 7
    th = np.vstack([system.box.sample(400, "random", 8), system.box.scaled(1.5).sample(100, "random", 9)])
    _assert_compiled_agrees(system, th)
    grid = grid_design(["left.handeye_yaw_deg", "right.handeye_pitch_deg"], [11, 9]).points(system.box)
    res = codegen.compile_variant(system, "fast").evaluate(np.vstack([grid, th[:100]]), matrices=True)
    lm, mr, Mc = res.lambda_min_sym, res.min_real_eig, res.matrices
    for k, n in enumerate(system.output_names):
        assert np.abs(mr[:, k] - conditions.min_real_eig(Mc[:, k])).max() <= AGREE_TOL, n
        assert np.abs(lm[:, k] - conditions.lambda_min_sym(Mc[:, k])).max() <= AGREE_TOL, n


def test_reference_paths_return_lambda_min_of_every_output_eq13(system, reference):
    """The QR reference paths (lane QR, one-point QR) compute λ_min of
    all K outputs in chunks (an earlier version left the fifth output's λ_min
    unset when K exceeded the matrices per call)."""
    th, ref = reference
    lib = codegen.compile_variant(system, "fast")
    for method in ("qr-lanes", "qr-point"):
        lm = lib.evaluate(th[:300], min_re_method=method).lambda_min_sym
        for k, n in enumerate(system.output_names):
            assert np.abs(lm[:, k] - ref[n]["lambda_min_sym"][:300]).max() <= AGREE_TOL, (method, n)
