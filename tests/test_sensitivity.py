"""Local sensitivities: JAX derivatives of critical speeds, boundaries, stable-interval ends,
eigenvalues and steady-state gains, for the built-in models and a model defined outside the
package, checked against independent routes (LAPACK eigenvalues + brentq crossings differenced
centrally; sympy on the closed form of U_c), and :func:`jaxmoto.elasticities`."""

import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

import jaxmoto
import jaxmoto.whipple as W
from jaxmoto.core import analysis
from jaxmoto.core.boundaries import boundaries_from_poly

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))
import single_track  # noqa: E402  (the README's worked example: a model defined outside the package)

CAR = single_track.SINGLE_TRACK
YC = jaxmoto.weir_125cc()
BIKE = W.meijaard_2007()
CAR_P = dict(CAR.reference_values)

# Central differences with a relative step h = 1e-5: the truncation error is ~h^2 q'''/q' (measured
# 2e-11..8e-9 relative at h = 1e-5 on these cases, scaling as h^2 between 1e-3 and 1e-5) and the
# rounding error ~ (root error ~1e-14 U from brentq on LAPACK eigenvalues) / (h |dq/dp| p / U),
# ~1e-9; so 1e-6 leaves a margin of 100 over both.
FD_STEP = 1e-5
FD_RTOL = 1e-6


def crossing(A_of, U0, kind, half=0.02):
    """Speed near U0 where an eigenvalue of A_of(U) (NumPy/LAPACK) crosses the imaginary axis:
    the real eigenvalue nearest zero ("divergence") or the largest real part of the complex
    eigenvalues ("oscillatory"), by brentq to full precision."""

    def g(U):
        lam = np.linalg.eigvals(np.asarray(A_of(U)))
        cplx = np.abs(lam.imag) > 1e-8 * max(1.0, np.abs(lam).max())
        if kind == "divergence":
            r = lam[~cplx].real
            return r[np.argmin(np.abs(r))]
        return lam[cplx].real.max()

    return brentq(g, U0 - half, U0 + half, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def _replace(p, name, x):
    return {**p, name: x} if isinstance(p, dict) else p.replace(**{name: x})


def _get(p, name):
    return float(p[name] if isinstance(p, dict) else getattr(p, name))


def fd_crossing(A_of_p, p, name, U0, kind, slope):
    """Central difference of the LAPACK/brentq crossing w.r.t. parameter ``name``; ``slope`` only
    centres the bracket of each perturbed root (brentq fails loudly if it is wrong)."""
    v = _get(p, name)
    h = FD_STEP * abs(v)

    def at(x):
        return crossing(lambda U: A_of_p(_replace(p, name, x), U), U0 + slope * (x - v), kind)

    return (at(v + h) - at(v - h)) / (2 * h)


def yc_A(control):
    return lambda p, U: jaxmoto.state_matrix(p, U, control)


def bike_A(p, v):
    return W.state_matrix(p, v)


def car_A(p, U):
    return analysis.state_matrix(CAR, p, U)


# (label, function p -> quantity, state matrix (p, U), kind of crossing, parameters to check)
CASES = [
    ("U_c", lambda p: jaxmoto.critical_speeds(p)["fixed"], yc_A("fixed"), "divergence", ["a", "m2", "Cg2", "Ca1"]),
    ("U_c'", lambda p: jaxmoto.critical_speeds(p)["free_divergence"], yc_A("free"), "divergence", ["a", "Z1", "t"]),
    ("U_c''", lambda p: jaxmoto.critical_speeds(p)["free_oscillatory"], yc_A("free"), "oscillatory",
     ["a", "Z1", "m2", "eps"]),
    ("fixed-control stable interval, upper end", lambda p: jaxmoto.stable_intervals(p, "fixed")[0][1],
     yc_A("fixed"), "oscillatory", ["m1", "hb", "Ix"]),
    ("weave", lambda p: W.critical_speeds(p)["weave"], bike_A, "oscillatory", ["c", "lam", "mB", "rF"]),
    ("capsize", lambda p: W.critical_speeds(p)["capsize"], bike_A, "divergence", ["c", "w", "zB", "IBxz"]),
    ("bicycle stable interval, low end", lambda p: W.stable_intervals(p)[0][0], bike_A, "oscillatory", ["xB", "mH"]),
    ("single-track critical speed", lambda p: analysis.critical_speeds(CAR, p)["divergence"], car_A, "divergence",
     ["m", "a", "Cf", "Cr"]),
    ("single-track stable interval, upper end", lambda p: analysis.stable_intervals(CAR, p)[0][1], car_A,
     "divergence", ["b", "Iz"]),
]  # fmt: skip


def _base(label):
    return CAR_P if "single-track" in label else BIKE if label in ("weave", "capsize") or "bicycle" in label else YC


# Quantities that share one function of the design (the critical speeds of Yeh & Chen, of the
# bicycle) are differentiated eagerly: JAX then compiles that function's kernel, its linearisation
# and its forward-mode Jacobian once for all of them (and for the tests below).  A quantity that is
# alone in its function is differentiated under one jax.jit, value and both modes in one program:
# about half the compile time of the three eager programs.
SHARED = {"U_c", "U_c'", "U_c''", "weave", "capsize"}


def value_grad_jacfwd(label, q, p):
    """``q(p)``, ``jax.grad(q)(p)`` (reverse mode) and ``jax.jacfwd(q)(p)`` (forward mode)."""
    if label in SHARED:
        return q(p), jax.grad(q)(p), jax.jacfwd(q)(p)
    return jax.jit(lambda p: (q(p), jax.grad(q)(p), jax.jacfwd(q)(p)))(p)


# The fast tier checks the route (implicit-function theorem on the boundaries, both modes, against
# central differences) on the single-track model, whose programs compile in seconds; the built-in
# models' cases compile their kernel, linearisation and Jacobian for minutes and run in the slow tier.
FAST_CASES = {"single-track critical speed", "single-track stable interval, upper end"}


@pytest.mark.parametrize(("label", "q", "A_of", "kind", "names"), [
    pytest.param(*c, id=c[0], marks=() if c[0] in FAST_CASES else pytest.mark.slow) for c in CASES])  # fmt: skip
def test_derivatives_match_central_differences_of_lapack_brentq_crossings(label, q, A_of, kind, names):
    p = _base(label)
    value, grad, jac = value_grad_jacfwd(label, q, p)
    U0 = float(value)
    for name in names:
        g = _get(grad, name)
        assert _get(jac, name) == pytest.approx(g, rel=1e-12, abs=1e-15), name
        want = fd_crossing(A_of, p, name, U0, kind, g)
        if name in ("Iz", "IBxz"):
            # A divergence speed solves det(stiffness) = 0, free of inertias: exactly 0 here, and
            # the differences are rounding (1e-8 relative per relative change is a loose cap).
            assert g == 0.0 and abs(want) * abs(_get(p, name)) / U0 < 1e-8, (label, name, want)
        else:
            assert g == pytest.approx(want, rel=FD_RTOL), (label, name, g, want)


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_derivative_of_u_c_equals_the_symbolic_derivative_of_the_closed_form():
    # P1 as written in the jaxmoto.yeh_chen.steady docstring, eq (8); U_c = sqrt(-1/P1), eq (10).
    names = "m1 m2 a b k Ca1 Ca2 Cg1 Cg2 H g iyy1 iyy2 iyy3 xi Rf Rr".split()
    s = dict(zip(names, sp.symbols(names), strict=True))
    M, l = s["m1"] + s["m2"], s["a"] + s["b"]
    m_f = (M * s["b"] + s["m1"] * s["k"]) / l
    m_r = (M * s["a"] - s["m1"] * s["k"]) / l
    kappa = s["Cg2"] / s["Ca2"] - s["Cg1"] / s["Ca1"]
    sg = s["iyy1"] / s["Rf"] + (s["iyy2"] + s["xi"] * s["iyy3"]) / s["Rr"]
    P1 = (m_f / s["Ca1"] - m_r / s["Ca2"] + kappa * (M * s["H"] + sg) / (M * s["g"] * s["H"])) / l
    Uc = sp.sqrt(-1 / P1)
    at = {s[n]: sp.Float(repr(float(getattr(YC, n))), 30) for n in names}
    grad = jax.grad(lambda p: jaxmoto.critical_speeds(p)["fixed"])(YC)
    assert float(Uc.subs(at)) == pytest.approx(jaxmoto.critical_speeds(YC)["fixed"], rel=1e-13)
    for name, value in grad.to_dict().items():
        if name in s:
            want = float(sp.diff(Uc, s[name]).subs(at).evalf(30))
            # Both are the exact derivative, evaluated in float64 (jax) and 30 digits (sympy): they
            # differ by rounding, a few eps times the condition of P1's sum (~1e3 here).
            assert float(value) == pytest.approx(want, rel=1e-10), name
        else:  # P1 does not depend on the other parameters: the derivative is exactly zero
            assert float(value) == 0.0, name


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_vmapped_gradients_equal_per_design_gradients():
    ts = jnp.array([0.06, 0.08, 0.10])
    m1s = jnp.array([20.0, 24.0, 28.0])

    def osc(t, m1):
        return jaxmoto.critical_speeds(YC.replace(t=t, m1=m1))["free_oscillatory"]

    batched = jax.vmap(jax.grad(osc, argnums=(0, 1)))(ts, m1s)
    # Per design: jax.grad of the same speed in every parameter (the program the tests above
    # compiled, so no new compilation), read at t and m1.
    for i in range(3):
        one = jax.grad(lambda p: jaxmoto.critical_speeds(p)["free_oscillatory"])(YC.replace(t=ts[i], m1=m1s[i]))
        for b, o in zip(batched, (one.t, one.m1), strict=True):
            # Same arithmetic, vectorised: agreement to rounding.
            assert float(b[i]) == pytest.approx(float(o), rel=1e-12)
    cs = jnp.array([0.06, 0.08, 0.10])
    batched = jax.vmap(jax.grad(lambda c: W.critical_speeds(BIKE.replace(c=c))["weave"]))(cs)
    for i in range(3):
        one = jax.grad(lambda p: W.critical_speeds(p)["weave"])(BIKE.replace(c=cs[i]))
        assert float(batched[i]) == pytest.approx(float(one.c), rel=1e-12)


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_a_boundary_that_does_not_exist_has_nan_derivative():
    # capsize is at 6.02 m/s: not in 0.5-5 m/s; U_c = 26.07 m/s is not in 0.5-20 m/s.  (One range for
    # both bicycle speeds: the weave at 4.29 m/s is in it.)  Every derivative is taken under one
    # jax.jit, one compiled program instead of an eager program per mode, speed and model.
    def capsize(p):
        return W.critical_speeds(p, (0.5, 5.0))["capsize"]

    def weave(p):
        return W.critical_speeds(p, (0.5, 5.0))["weave"]

    def u_c(p):
        return jaxmoto.critical_speeds(p, (0.5, 20.0))["fixed"]

    g, jf, g_yc, g_weave = jax.jit(
        lambda bike, yc: (jax.grad(capsize)(bike), jax.jacfwd(capsize)(bike), jax.grad(u_c)(yc), jax.grad(weave)(bike))
    )(BIKE, YC)
    assert all(math.isnan(float(v)) for v in g.to_dict().values())
    assert all(math.isnan(float(v)) for v in jf.to_dict().values())
    assert all(math.isnan(float(v)) for v in g_yc.to_dict().values())
    # ... while the speeds that do exist keep finite derivatives.
    assert all(math.isfinite(float(v)) for v in g_weave.to_dict().values())


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_boundary_arrays_under_jacfwd_and_grad():
    # Under a transformation the boundaries and intervals are arrays; unused slots are NaN and
    # so is their forward-mode derivative; reverse mode through an existing slot is not poisoned.
    # The values and both modes under one jax.jit: one compiled program, not one per transformation.
    def speeds(t):
        return jaxmoto.stability_boundaries(YC.replace(t=t), "free")[0]

    def intervals(t):
        return jaxmoto.stable_intervals(YC.replace(t=t), "free")

    speed, jac, g, iv = jax.jit(
        lambda t: (speeds(t), jax.jacfwd(speeds)(t), jax.grad(lambda t: speeds(t)[1])(t), jax.jacfwd(intervals)(t))
    )(jnp.float64(YC.t))
    assert speed.shape == (8,) and int(jnp.sum(jnp.isfinite(speed))) == 3
    assert bool(jnp.all(jnp.isfinite(jac[:3]))) and bool(jnp.all(jnp.isnan(jac[3:])))
    assert float(g) == pytest.approx(float(jac[1]), rel=1e-12)
    assert iv.shape == (5, 2) and bool(jnp.all(jnp.isfinite(iv[0]))) and bool(jnp.all(jnp.isnan(iv[1:])))
    # The free-control interval is (U_c'', U_c'): its upper end is U_c' (boundary 1 of 3: U_c'',
    # U_c', and the oscillatory one at 50.5 m/s), whose derivative in t is checked against central
    # differences of the LAPACK + brentq divergence crossing, an independent route (FD_RTOL: see
    # FD_STEP above); the derivative under test only centres brentq's brackets.
    want = fd_crossing(yc_A("free"), YC, "t", float(speed[1]), "divergence", float(iv[0, 1]))
    assert float(iv[0, 1]) == pytest.approx(want, rel=FD_RTOL)


def test_refinement_values_are_unchanged_under_differentiation():
    # The custom_jvp primal is the plain iteration: bit-identical boundaries (surveys and the
    # HDF5 contract depend on them).
    # The polynomial is only the input here: built by one compiled program (eagerly it is hundreds of
    # small dispatches, ~2.5 s); the refinement itself runs eagerly, plain and under jvp.
    Q = jax.jit(jaxmoto.yeh_chen.YEH_CHEN.charpoly_in_speed, static_argnums=1)(YC, "free")
    support = jaxmoto.yeh_chen.YEH_CHEN.charpoly_support("free")
    plain = boundaries_from_poly(Q, 0.5, 60.0, support=support)[0]
    primal, _ = jax.jvp(lambda Q: boundaries_from_poly(Q, 0.5, 60.0, support=support)[0], (Q,), (jnp.ones_like(Q),))
    assert np.array_equal(np.asarray(plain), np.asarray(primal), equal_nan=True)
    assert list(jaxmoto.critical_speeds(YC).values()) == pytest.approx([26.0731, 8.14784, 5.86601], abs=1e-4)


# Slow tier for the built-in models: their eig programs and Jacobians compile for ~30 s each.
@pytest.mark.parametrize("which", [pytest.param("yeh_chen", marks=pytest.mark.slow),
                                   pytest.param("whipple", marks=pytest.mark.slow), "single_track"])  # fmt: skip
def test_eigenvalue_derivatives_match_central_differences_of_lapack(which):
    # Distinct eigenvalues: jnp.linalg.eig's JVP.  Central differences of NumPy's eigenvalues with
    # h = 1e-5 relative: truncation ~h^2, rounding ~1e-13 / (h |d lambda/dp| p): below 1e-7.
    if which == "yeh_chen":
        p, name, U, eig, A = YC, "t", 10.0, lambda p: jaxmoto.eigenvalues(p, 10.0, "free"), yc_A("free")
    elif which == "whipple":
        p, name, U, eig, A = BIKE, "c", 5.0, lambda p: W.eigenvalues(p, 5.0), bike_A
    else:
        p, name, U, eig, A = CAR_P, "Cf", 30.0, lambda p: analysis.eigenvalues(CAR, p, 30.0), car_A
    lam0 = np.asarray(eig(p))
    jac = jax.jacfwd(lambda x: eig(_replace(p, name, x)).real)(_get(p, name))
    g = jax.grad(lambda x: eig(_replace(p, name, x))[0].real)(_get(p, name))
    assert float(g) == pytest.approx(float(jac[0]), rel=1e-12)
    v = _get(p, name)
    h = FD_STEP * abs(v)

    def lapack(x):  # match NumPy's eigenvalues to jaxmoto's order
        lam = np.linalg.eigvals(np.asarray(A(_replace(p, name, x), U)))
        return np.array([lam[np.argmin(np.abs(lam - z))] for z in lam0])

    fd = (lapack(v + h) - lapack(v - h)) / (2 * h)
    np.testing.assert_allclose(np.asarray(jac), fd.real, rtol=FD_RTOL, atol=FD_RTOL * np.abs(fd).max())


def test_steady_state_gain_derivative_matches_the_closed_form():
    # The gain is solved from the model matrices; the closed form r1 / (1 + P1 U^2) of eq (5) is a
    # different route; central differences of it (h = 1e-5 relative) are good to ~1e-9.
    def gain(a):
        return jaxmoto.yeh_chen.steady_state(YC.replace(a=a), 10.0, "fixed")["delta"]["curvature"]

    def closed(a):
        cc = jaxmoto.yeh_chen.curvature_coefficients(YC.replace(a=a))
        return float(cc.r1 / (1 + cc.P1 * 100.0))

    a, h = float(YC.a), FD_STEP * float(YC.a)
    assert float(jax.grad(gain)(a)) == pytest.approx((closed(a + h) - closed(a - h)) / (2 * h), rel=FD_RTOL)
    assert float(jax.jacfwd(gain)(a)) == pytest.approx(float(jax.grad(gain)(a)), rel=1e-12)


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_elasticities_of_the_bicycle_speeds_in_gravity_are_one_half():
    # M q'' + v C1 q' + (g K0 + v^2 K2) q = 0 keeps its form under g -> s g, v -> sqrt(s) v,
    # t -> t / sqrt(s): every critical speed is proportional to sqrt(g).
    for q in ("weave", "capsize"):
        e = jaxmoto.elasticities(BIKE, q)
        assert e["g"] == pytest.approx(0.5, abs=1e-12)
        assert list(e) == sorted(e, key=lambda k: -abs(e[k]))


def test_elasticities_of_a_model_defined_outside_the_package():
    # U_crit = (a + b) sqrt(Cf Cr / (m (a Cf - b Cr))): elasticity -1/2 in m, 0 in Iz, and
    # homogeneous of degree 1/2 in (a, b) and in (Cf, Cr).
    e = jaxmoto.elasticities(CAR, CAR_P, "divergence")
    assert e["m"] == pytest.approx(-0.5, abs=1e-12) and e["Iz"] == 0.0
    assert e["a"] + e["b"] == pytest.approx(0.5, abs=1e-12)
    assert e["Cf"] + e["Cr"] == pytest.approx(0.5, abs=1e-12)
    # speed_range is honoured: U_crit = 42.46 m/s is not in 0.5-30 m/s, so there are no elasticities.
    # (Checked here, not on Yeh & Chen: the same code path, and this model's program compiles in
    # about a second, Yeh & Chen's in about 20.)
    with pytest.raises(ValueError, match=r"divergence of this single_track design is nan within \(0\.5, 30\.0\)"):
        jaxmoto.elasticities(CAR, CAR_P, "divergence", speed_range=(0.5, 30.0))


@pytest.mark.slow  # compiles a derivative of a built-in model's critical speeds (minutes)
def test_elasticities_table_of_yeh_chen():
    e = jaxmoto.elasticities(YC, "free_oscillatory")
    assert set(e) == {i.name for i in jaxmoto.yeh_chen.PARAMETERS}
    assert list(e)[-1] == "B" and math.isnan(e["B"])  # B = 0 in Table 1: no log-derivative, listed last
    finite = [v for v in e.values() if math.isfinite(v)]
    assert finite == sorted(finite, key=lambda v: -abs(v))
    # One elasticity against its definition Z1 (dU/dZ1) / U evaluated by the independent route:
    # U_c'' as the LAPACK + brentq crossing and dU/dZ1 as its central difference (FD_RTOL: see
    # FD_STEP above; the value under test only centres brentq's brackets).
    z1 = float(YC.Z1)
    U = crossing(lambda U: yc_A("free")(YC, U), jaxmoto.critical_speeds(YC)["free_oscillatory"], "oscillatory")
    dU = fd_crossing(yc_A("free"), YC, "Z1", U, "oscillatory", e["Z1"] * U / z1)
    assert e["Z1"] == pytest.approx(z1 * dU / U, rel=FD_RTOL)
    e_fixed = jaxmoto.elasticities(YC, "fixed")
    assert e_fixed["t"] == 0.0  # U_c = sqrt(-1/P1) does not depend on the trail
    gain = jaxmoto.elasticities(YC, lambda p: jaxmoto.yeh_chen.steady_state(p, 10.0, "fixed")["delta"]["curvature"])
    assert math.isfinite(gain["a"])
    with pytest.raises(ValueError, match="unknown quantity"):
        jaxmoto.elasticities(YC, "weave")
    with pytest.raises(ValueError, match="non-physical"):
        jaxmoto.elasticities(YC.replace(m1=-1.0), "fixed")
