"""Every stability boundary in the speed range, whatever the grid (jaxmoto.core.boundaries), and
undefined equations reported invalid (issue 20).

References are independent of the characteristic-polynomial route under test: closed forms of
the toy models (tests/toy_models.py), and LAPACK eigenvalues of the state matrices (NumPy
``eigvals``) with brentq on ``prod(lambda)`` (a real eigenvalue through zero) or
``prod_(i<j)(lambda_i + lambda_j)`` (a complex pair through the imaginary axis: Orlando's
formula), bracketed on a fine grid.  Boundary speeds are refined to ~1e-13 m/s by both routes;
what limits agreement is evaluating the characteristic polynomial's coefficients, monomials in U:
1e-9 m/s for the built-in models; 1e-8 m/s for the toy model, whose complex pair's real part
(U^2 - 105 U + 500 near 5 m/s) cancels terms 1e7 times its value.  Both are far below every
separation tested except the 1e-7 m/s pair, which is checked for kinds and order.
"""

import math

import jax
import numpy as np
import pytest
import toy_models
from numpy_whipple import whipple_A
from scipy.optimize import brentq

import jaxmoto
from jaxmoto.core import BoundaryKind, analysis
from jaxmoto.core.boundaries import find_boundaries
from jaxmoto.core.modes import state_matrix_sweep
from jaxmoto.outputs.reader import open_survey
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SpecError, SurveySpec
from jaxmoto.yeh_chen.model import YEH_CHEN

OSC, DIV = "oscillatory", "divergence"

#: The design of issue 20 (the rest at meijaard_2007()): weave and capsize 0.0021 m/s apart.
ISSUE_DESIGN = dict(w=1.0200609810107406, c=0.06217159140269635, lam=0.22493509932057273, xB=0.3395944308250367,
                    zB=-0.914010261590433, mB=74.43073899886282, IBxx=9.346724714551822, xH=0.8404432055576077,
                    zH=-0.6197137842623646, mH=2.8685930296741127)  # fmt: skip
#: Its weave and capsize speeds as the issue gives them (BicycleParameters' canonical matrices,
#: NumPy eigenvalues, brentq).
ISSUE_WEAVE, ISSUE_CAPSIZE = 4.660253505412936, 4.662376312965126


def _lapack_functions(lam):
    """(count of eigenvalues with positive real part, D0 = prod lambda, D1 = prod_(i<j) (l_i + l_j))."""
    scale = max(1.0, float(np.max(np.abs(lam))))
    n = int(np.sum(lam.real > 1e-9 * scale))
    i, j = np.triu_indices(lam.size, 1)
    return n, float(np.prod(lam).real), float(np.prod(lam[i] + lam[j]).real)


def lapack_boundaries(A_of, lo, hi, n_fine=4000):
    """[(speed, kind, destabilising)] from LAPACK eigenvalues of ``A_of(U)`` (see the module docstring)."""
    grid = np.linspace(lo, hi, n_fine)
    f = [_lapack_functions(lam) for lam in np.linalg.eigvals(A_of(grid))]
    out = []
    for k in range(n_fine - 1):
        jump = f[k + 1][0] - f[k][0]
        if jump:
            which = 1 if jump % 2 else 2
            U = brentq(lambda U, w=which: _lapack_functions(np.linalg.eigvals(A_of(U)))[w], grid[k], grid[k + 1],
                       xtol=1e-14, rtol=1e-15)  # fmt: skip
            out.append((U, DIV if jump % 2 else OSC, jump > 0))
    return out


def assert_same_boundaries(got, want, tol=1e-9):
    assert [(b.kind, b.destabilising) for b in got] == [(k, d) for _, k, d in want], (got, want)
    np.testing.assert_allclose([b.speed for b in got], [u for u, _, _ in want], atol=tol, rtol=0)


def test_the_issue_design_has_weave_and_capsize_2_mm_per_s_apart_with_no_grid():
    p = jaxmoto.whipple.meijaard_2007().replace(**ISSUE_DESIGN)
    got = jaxmoto.whipple.stability_boundaries(p, (0.5, 10.0))
    assert_same_boundaries(got, [(ISSUE_WEAVE, OSC, False), (ISSUE_CAPSIZE, DIV, True)])
    cs = jaxmoto.whipple.critical_speeds(p, (0.5, 10.0))
    assert cs["weave"] == pytest.approx(ISSUE_WEAVE, abs=1e-9)
    assert cs["capsize"] == pytest.approx(ISSUE_CAPSIZE, abs=1e-9)
    ((lo, hi),) = jaxmoto.whipple.stable_intervals(p, (0.5, 10.0))
    assert (lo, hi) == (pytest.approx(ISSUE_WEAVE, abs=1e-9), pytest.approx(ISSUE_CAPSIZE, abs=1e-9))
    # classify (LAPACK eigenvalues) agrees with the boundaries on each side
    S = jaxmoto.StabilityClass
    assert [jaxmoto.whipple.classify(p, U) for U in (4.659, 4.6613, 4.665)] == [S.OSCILLATORY, S.STABLE, S.DIVERGENT]


@pytest.mark.parametrize("gap", [1e-3, 1e-5, 1e-7])
def test_crossings_of_different_kinds_a_hair_apart_are_both_found_on_a_coarse_grid(gap):
    # Toy model: complex pair stabilises at Ua = 5, real eigenvalue destabilises at Ur = 5 + gap.
    p = toy_models.crossings(Ua=5.0, Ur=5.0 + gap)
    got = analysis.stability_boundaries(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0))
    assert_same_boundaries(got, [(5.0, OSC, False), (5.0 + gap, DIV, True)], tol=1e-8)
    ((lo, hi),) = analysis.stable_intervals(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0))
    assert lo < hi and hi - lo == pytest.approx(gap, abs=1e-8)


def _weave(p, lo=4.5, hi=4.8):
    A = whipple_A(p)
    return brentq(lambda v: _lapack_functions(np.linalg.eigvals(A(v)))[2], lo, hi, xtol=1e-14, rtol=1e-15)


def _capsize(p, lo=4.5, hi=4.8):
    A = whipple_A(p)
    return brentq(lambda v: _lapack_functions(np.linalg.eigvals(A(v)))[1], lo, hi, xtol=1e-14, rtol=1e-15)


@pytest.mark.parametrize("gap", [1e-3, 1e-5, 1e-7])
def test_whipple_designs_built_with_weave_a_hair_below_capsize_keep_both(gap):
    # IBxx moves the weave speed and not the capsize speed: bisect it (LAPACK + brentq route) until
    # weave sits `gap` below capsize, then survey the design on the single-point API's grid.
    base = jaxmoto.whipple.meijaard_2007().replace(**ISSUE_DESIGN)
    capsize = _capsize(base)

    def offset(IBxx):
        return capsize - _weave(base.replace(IBxx=IBxx)) - gap

    p = base.replace(IBxx=brentq(offset, 0.98 * ISSUE_DESIGN["IBxx"], 1.02 * ISSUE_DESIGN["IBxx"], xtol=1e-15))
    weave = _weave(p)
    assert capsize - weave == pytest.approx(gap, rel=1e-3)
    got = jaxmoto.whipple.stability_boundaries(p, (0.5, 10.0))
    assert_same_boundaries(got, [(weave, OSC, False), (_capsize(p), DIV, True)])


def test_yeh_chen_free_control_with_the_oscillatory_boundary_a_hair_below_the_divergence_keeps_both():
    # The steering damper B raises U_c'' (oscillatory) towards U_c' (divergence, independent of B).
    base = jaxmoto.weir_125cc()

    def A_of(p):
        return lambda U: np.asarray(state_matrix_sweep(YEH_CHEN, p, np.atleast_1d(np.asarray(U, float)),
                                                       "free")).reshape((*np.shape(U), 6, 6))  # fmt: skip

    def osc(B):
        f = A_of(base.replace(B=B))
        return brentq(lambda U: _lapack_functions(np.linalg.eigvals(f(U)))[2], 7.0, 8.3, xtol=1e-14, rtol=1e-15)

    Ucp = 8.147836270606577  # U_c' = sqrt(-1/P2), eq (20) (README, Table 1)
    B = brentq(lambda B: Ucp - osc(B) - 1e-5, 30.0, 30.6, xtol=1e-13)  # B = 30.5: U_c" passes U_c'
    p = base.replace(B=B)
    got = jaxmoto.stability_boundaries(p, "free", (0.5, 20.0))
    # The fine-grid LAPACK route merges the pair (1e-5 m/s inside one 0.01 m/s cell), so the two
    # come from brentq in their own brackets; the other boundaries from the fine grid.
    div = brentq(lambda U: _lapack_functions(np.linalg.eigvals(A_of(p)(U)))[1], 8.0, 8.3, xtol=1e-14, rtol=1e-15)
    pair = [(osc(B), OSC, False), (div, DIV, True)]
    rest = [b for b in lapack_boundaries(A_of(p), 0.5, 20.0, n_fine=2000) if abs(b[0] - div) > 0.05]
    assert div - osc(B) == pytest.approx(1e-5, rel=1e-3)
    assert_same_boundaries(got, sorted(pair + rest))


def test_a_stable_window_narrower_than_the_grid_between_two_oscillatory_crossings():
    # sigma = (U - 5)(U - 5.01): the complex pair is stable only on (5, 5.01); the real eigenvalue
    # -(U - 0.01) is stable throughout.
    p = toy_models.crossings(q=-1.0, Ur=0.01, Ua=5.0, Ub=5.01)
    got = analysis.stability_boundaries(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0))
    assert_same_boundaries(got, [(5.0, OSC, False), (5.01, OSC, True)], tol=1e-8)
    assert analysis.stable_intervals(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0)) == [
        (pytest.approx(5.0, abs=1e-8), pytest.approx(5.01, abs=1e-8))]  # fmt: skip


@pytest.mark.parametrize("at", [5.0, 6.1, 2.7, 7.77])
@pytest.mark.parametrize(("s", "stable"), [(-1.0, True), (1.0, False)])
def test_a_tangency_that_changes_no_count_is_not_a_boundary(s, stable, at):
    # sigma = s (U - at)^2 touches zero and keeps its sign on both sides; rounding splits the
    # double root ~1e-6 m/s apart at some speeds (6.1, 2.7, 7.77), which must not become a window.
    p = toy_models.crossings(q=-1.0, Ur=0.01, s=s, Ua=at, Ub=at)
    assert analysis.stability_boundaries(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0)) == []
    want = [(0.5, 10.0)] if stable else []
    assert analysis.stable_intervals(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0)) == want


def test_a_root_exactly_on_a_halving_point_is_found_there():
    # 5.25 m/s is the midpoint of (0.5, 10) -- the first halving of the isolation: the boundary
    # function is exactly zero at an end of its bracket.
    p = toy_models.crossings(Ur=5.25, Ua=0.1)
    got = analysis.stability_boundaries(toy_models.CROSSINGS, p, speed_range=(0.5, 10.0))
    assert_same_boundaries(got, [(5.25, DIV, True)], tol=1e-8)


def _random_whipple_spec(n, speeds):
    ref = jaxmoto.whipple.WHIPPLE.as_dict(jaxmoto.whipple.meijaard_2007())
    lo_hi = {k: sorted((0.7 * ref[k], 1.3 * ref[k])) for k in ISSUE_DESIGN}
    return SurveySpec.from_dict({
        "name": "random_whipple", "model": "whipple_meijaard_2007", "chunk": n,
        "speeds": {"start": 0.5, "stop": 10.0, "count": speeds},
        "sampling": {"method": "uniform", "count": n, "seed": 20},
        "parameters": {k: {"min": a, "max": b} for k, (a, b) in lo_hi.items()}})  # fmt: skip


def test_random_whipple_designs_surveyed_on_20_speeds_have_the_lapack_boundaries(tmp_path):
    spec = _random_whipple_spec(48, 20)
    r = open_survey(run_survey(spec, tmp_path / "r.h5", progress=False))
    names = jaxmoto.whipple.PARAMETER_NAMES
    checked = 0
    for i in np.nonzero(r.designs["valid"] == 0)[0]:
        p = jaxmoto.whipple.meijaard_2007().replace(**{k: float(r.designs[k][i]) for k in names})
        want = lapack_boundaries(whipple_A(p), 0.5, 10.0)
        b = r.designs["boundaries"]["free"]
        got = [
            jaxmoto.Boundary(float(s), BoundaryKind(int(k)).name.lower(), bool(d > 0))
            for s, k, d in zip(b["speed"][i], b["kind"][i], b["direction"][i], strict=True)
            if math.isfinite(s)
        ]
        assert int(b["count"][i]) == len(got)
        assert_same_boundaries(got, want)
        weave = [u for u, k, d in want if k == OSC and not d]
        cs = r.designs["critical_speed"]["weave"][i]
        assert (math.isnan(cs) and not weave) or cs == pytest.approx(weave[0], abs=1e-9)
        checked += 1
    assert checked >= 30


def test_a_survey_of_the_issue_design_on_20_speeds_agrees_with_the_single_point_api(tmp_path):
    spec = SurveySpec.from_dict({"name": "issue20", "model": "whipple_meijaard_2007", "overrides": ISSUE_DESIGN,
                                 "speeds": {"start": 0.5, "stop": 10.0, "count": 20}})  # fmt: skip
    r = open_survey(run_survey(spec, tmp_path / "i.h5", progress=False))
    assert r.designs["critical_speed"]["weave"][0] == pytest.approx(ISSUE_WEAVE, abs=1e-9)
    assert r.designs["critical_speed"]["capsize"][0] == pytest.approx(ISSUE_CAPSIZE, abs=1e-9)
    np.testing.assert_allclose(r.designs["stable_intervals"]["free"][0, 0], [ISSUE_WEAVE, ISSUE_CAPSIZE], atol=1e-9)
    assert r.designs["boundaries"]["free"]["kind"][0, :2].tolist() == [2, 1]
    assert r.designs["boundaries"]["free"]["direction"][0, :2].tolist() == [-1, 1]


# -- undefined equations ----------------------------------------------------------------------


def test_a_descriptor_undefined_below_a_mass_is_invalid_in_surveys_and_never_classed(tmp_path):
    spec = SurveySpec.from_dict({"name": "hole", "model": toy_models.UNDEFINED, "sampling": {"method": "grid"},
                                 "speeds": {"start": 1.0, "stop": 10.0, "count": 4},
                                 "parameters": {"m": {"values": [500.0, 900.0, 1500.0, 2000.0]}}})  # fmt: skip
    r = open_survey(run_survey(spec, tmp_path / "h.h5", progress=False))
    code = jaxmoto.Validity.EQUATIONS_UNDEFINED
    assert r.designs["valid"].tolist() == [code, code, 0, 0]
    assert (r.points["class"]["default"][:2] == -1).all() and (r.points["class"]["default"][2:] >= 0).all()
    assert r.attrs["invalid_designs"] == '{"equations_undefined": 2}'


def test_an_all_nan_descriptor_is_refused_when_the_survey_is_defined():
    # Its base design (every design) has no equations: the spec says so before anything runs.
    with pytest.raises(SpecError, match=r"non-physical .*EQUATIONS_UNDEFINED"):
        SurveySpec.from_dict({"name": "nan", "model": toy_models.ALL_NAN, "sampling": {"method": "grid"},
                              "speeds": {"start": 1.0, "stop": 10.0, "count": 4},
                              "parameters": {"m": {"values": [1.0, 2.0, 3.0]}}})  # fmt: skip


def test_the_single_point_api_refuses_undefined_equations_naming_the_model_and_entries():
    with pytest.raises(ValueError, match=r"equations undefined .*toy_undefined: M\[0, 0\] = nan"):
        analysis.classify(toy_models.UNDEFINED, {"m": 500.0, "k": 1e4}, 10.0)
    assert analysis.classify(toy_models.UNDEFINED, {"m": 1500.0, "k": 1e4}, 10.0) == jaxmoto.StabilityClass.STABLE
    codes = jax.vmap(toy_models.UNDEFINED.validity)({"m": np.array([500.0, 1500.0]), "k": np.array([1e4, 1e4])})
    assert codes.tolist() == [jaxmoto.Validity.EQUATIONS_UNDEFINED, 0]


def test_a_descriptor_returning_a_list_is_a_one_line_error_saying_what_was_expected():
    expected = r"toy_listed: descriptor\(p, 'default'\) must return \(M, \{power of U: A_k\}\)"
    with pytest.raises(ValueError, match=expected):
        analysis.eigenvalues(toy_models.LISTED, {"m": 1.0}, 10.0)


def test_a_polynomial_in_lambda_squared_has_its_real_crossing_and_no_hurwitz_candidates():
    # lambda^4 + 3 lambda^2 + (U - 2): no odd power of lambda, so Delta_(n-1) is structurally zero
    # (its expansion has no term); it used to fail at trace time.  det A changes sign at U = 2.
    Q = np.zeros((5, 2))
    Q[4, 0], Q[2, 0], Q[0, 0], Q[0, 1] = 1.0, 3.0, -2.0, 1.0
    b = find_boundaries(jax.numpy.asarray(Q), 0.5, 10.0, support=Q != 0)
    assert int(b.count) == 1
    assert float(b.speed[0]) == pytest.approx(2.0, abs=1e-13)
    assert int(b.kind[0]) == BoundaryKind.DIVERGENCE
