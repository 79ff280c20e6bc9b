"""Classification, stability boundaries, critical speeds and strategy cases."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import jaxmoto
from jaxmoto import StabilityClass as S
from jaxmoto.yeh_chen.equations import state_space_kernel

P = jaxmoto.weir_125cc()
# A design found by random search whose free-control critical speed lies just above the
# fixed-control one (case C); its trail moves it through case B to case A.
CASE_C = jaxmoto.yeh_chen.consistent(P.replace(
    a=0.7299, b=0.44, c1=0.0147, t=0.1106, eps=0.3101, k=0.5826, h1=0.8413, h2=0.3804, m1=29.3086,
    Ca1=7321.0915, Ca2=12646.9782, Cg1=927.4152, Cg2=641.2114, iyy1=0.2718, iyy2=0.3831, hb=0.8619,
))  # fmt: skip


#: Parameters varied by +-40 % for the random designs of this file (wider than the model tests' 20 %).
WIDE = ["a", "b", "c1", "t", "eps", "k", "h1", "h2", "m1", "Ca1", "Ca2", "Cg1", "Cg2", "iyy1", "hb"]


def det_A(p, U, control):
    return float(np.linalg.det(np.asarray(jaxmoto.state_matrix(p, U, control))))


# The state matrix kernel without the public API's per-call checks, for root finding on many designs.
_state_matrices = jax.jit(jax.vmap(lambda p, U, c: state_space_kernel(p, U, c)[0], in_axes=(None, 0, None)),
                          static_argnums=2)  # fmt: skip


def lowest_real_crossing(p, control, hi):
    """Lowest speed in [0.5, hi] where det A (LAPACK LU) changes sign, by brentq; NaN if none.

    Independent of jaxmoto's closed forms and of its polynomial route: a real eigenvalue crosses
    zero exactly where det A does."""

    def det(U):
        return float(np.linalg.det(np.asarray(_state_matrices(p, jnp.array([U]), control))[0]))

    grid = np.geomspace(0.5, hi, 400)
    d = np.linalg.det(np.asarray(_state_matrices(p, jnp.asarray(grid), control)))
    change = np.nonzero(np.sign(d[1:]) != np.sign(d[:-1]))[0]
    if change.size == 0:
        return math.nan
    i = change[0]
    return brentq(det, grid[i], grid[i + 1], xtol=1e-13)


def test_classes_follow_the_signs_of_real_and_complex_eigenvalues():
    for control in ("fixed", "free"):
        for U in np.linspace(0.7, 59.0, 40):
            lam = np.asarray(jaxmoto.eigenvalues(P, U, control))
            real_up = np.any((lam.real > 1e-7) & (np.abs(lam.imag) < 1e-9))
            cplx_up = np.any((lam.real > 1e-7) & (np.abs(lam.imag) >= 1e-9))
            expected = S(int(real_up) + 2 * int(cplx_up))
            assert jaxmoto.classify(P, U, control) == expected, (control, U)


def test_both_class_occurs_when_a_real_and_a_complex_mode_are_unstable():
    # Free control above the weave boundary near 50.5 m/s keeps the divergent real mode.
    assert jaxmoto.classify(P, 55.0, "free") == S.BOTH


def test_eigenvalues_are_sorted_by_decreasing_real_part():
    lam = np.asarray(jaxmoto.eigenvalues(P, 10.0, "free"))
    assert np.all(np.diff(lam.real) <= 0)


def test_closed_form_critical_speeds_equal_the_numerical_zero_crossings(random_designs):
    # det A changes sign exactly where a real eigenvalue crosses zero; brentq on det A is an
    # independent root finder (no grid, no bisection on counts).
    for p in [P, *random_designs(6, 5, names=WIDE, spread=0.4)]:
        crit = jaxmoto.critical_speeds(p, (0.5, 200.0))
        for key, control in (("fixed", "fixed"), ("free_divergence", "free")):
            u = crit[key]
            if math.isnan(u):
                grid = np.linspace(0.5, 200.0, 400)
                d = [det_A(p, U, control) for U in grid]
                assert np.all(np.sign(d) == np.sign(d[0])), key
                continue
            root = brentq(lambda U, c=control, q=p: det_A(q, U, c), u * 0.99, u * 1.01, xtol=1e-12)
            # Both are exact up to round-off (observed <= 2e-13 m/s); 1e-9 m/s leaves room.
            assert u == pytest.approx(root, abs=1e-9)


def test_oscillatory_critical_speed_is_where_the_complex_pair_crosses():
    def max_complex_real_part(U):
        lam = np.linalg.eigvals(np.asarray(jaxmoto.state_matrix(P, U, "free")))
        return lam[np.abs(lam.imag) > 1e-6].real.max()

    root = brentq(max_complex_real_part, 5.0, 6.5, xtol=1e-12)
    assert jaxmoto.critical_speeds(P)["free_oscillatory"] == pytest.approx(root, abs=1e-6)


def test_boundaries_have_kinds_and_directions():
    b = jaxmoto.stability_boundaries(P, "free")
    assert [(x.kind, x.destabilising) for x in b] == [
        ("oscillatory", False),
        ("divergence", True),
        ("oscillatory", True),
    ]
    crit = jaxmoto.critical_speeds(P)
    assert b[0].speed == pytest.approx(crit["free_oscillatory"], abs=1e-9)
    assert b[1].speed == pytest.approx(crit["free_divergence"], abs=1e-9)


def test_a_real_pair_turning_complex_is_not_a_boundary():
    # Free control below ~0.6 m/s: the unstable pair is real (divergent), above it complex
    # (oscillatory).  The class changes but no eigenvalue crosses the imaginary axis.
    assert jaxmoto.classify(P, 0.5, "free") == S.DIVERGENT
    assert jaxmoto.classify(P, 1.0, "free") == S.OSCILLATORY
    assert jaxmoto.stability_boundaries(P, "free", (0.45, 3.0)) == []


def test_critical_speed_is_nan_when_none_lies_in_the_speed_range():
    crit = jaxmoto.critical_speeds(P, (10.0, 20.0))
    assert all(math.isnan(v) for v in crit.values())


def test_fixed_control_critical_speed_is_nan_for_an_understeer_design():
    p = P.replace(Cg2=2500.0)  # more rear camber stiffness: understeer
    assert float(jaxmoto.yeh_chen.curvature_coefficients(p).P1) > 0
    assert math.isnan(jaxmoto.critical_speeds(p)["fixed"])
    assert jaxmoto.yeh_chen.strategy_case(p) in ("fixed_understeer", "both_understeer")


def test_stable_intervals_of_fixed_control():
    (lo, hi),  = jaxmoto.stable_intervals(P, "fixed")  # fmt: skip
    assert lo == pytest.approx(jaxmoto.critical_speeds(P)["fixed"], abs=1e-9)
    assert 50.0 < hi < 60.0  # a weave-type oscillation appears at high speed
    assert jaxmoto.classify(P, 0.5 * (lo + hi), "fixed") == S.STABLE


def test_strategy_case_agrees_with_the_order_of_the_numerical_crossings(random_designs):
    seen = set()
    for p in random_designs(20, 11, names=WIDE, spread=0.4) + random_designs(
        20, 12, base=CASE_C, names=WIDE, spread=0.4
    ):
        case = jaxmoto.yeh_chen.strategy_case(p)
        # The crossings found numerically (not critical_speeds, which uses the same closed
        # forms as strategy_case).
        Uc, Ucp = lowest_real_crossing(p, "fixed", 500.0), lowest_real_crossing(p, "free", 500.0)
        if case == "A":
            assert Ucp < Uc
        elif case == "C":
            assert Ucp > Uc
        elif case == "fixed_understeer":
            assert math.isnan(Uc) and not math.isnan(Ucp)
        elif case == "free_understeer":
            assert not math.isnan(Uc) and math.isnan(Ucp)
        elif case == "both_understeer":
            assert math.isnan(Uc) and math.isnan(Ucp)
        seen.add(case)
    assert {"A", "C"} <= seen


def test_strategy_case_b_when_the_critical_speeds_coincide():
    # Tune the trail until U_c' = U_c (found by brentq on the numerical crossings), then the
    # tolerance decides; a few per cent either way gives A and C.
    def gap(t):
        c = jaxmoto.critical_speeds(CASE_C.replace(t=t), (0.1, 1000.0))
        return c["free_divergence"] - c["fixed"]

    t = brentq(gap, 0.10, 0.12, xtol=1e-12)
    assert jaxmoto.yeh_chen.strategy_case(CASE_C.replace(t=t)) == "B"
    assert jaxmoto.yeh_chen.strategy_case(CASE_C.replace(t=t * 0.97)) == "A"
    assert jaxmoto.yeh_chen.strategy_case(CASE_C.replace(t=t * 1.03)) == "C"
    assert jaxmoto.yeh_chen.strategy_case(CASE_C.replace(t=t * 1.0005), rtol=1e-6) == "C"


def test_bad_speed_range_is_a_clear_error():
    with pytest.raises(ValueError, match="speed_range"):
        jaxmoto.critical_speeds(P, (10.0, 5.0))
    with pytest.raises(ValueError, match="speed_range"):
        jaxmoto.stable_intervals(P, "free", (0.0, 5.0))


def test_the_lowest_boundary_takes_its_derivative_from_its_own_slot_only():
    # A second boundary of the same kind whose tangent is NaN (e.g. a tangential crossing, where
    # the implicit-function theorem divides by zero) must not poison the lowest one's derivative.
    from jaxmoto.core.stability import lowest_where

    speed, mask = jnp.array([3.0, 1.0, 2.0]), jnp.array([True, True, False])
    value, tangent = jax.jvp(lambda s: lowest_where(s, mask), (speed,), (jnp.array([jnp.nan, 5.0, 7.0]),))
    assert (float(value), float(tangent)) == (1.0, 5.0)
    assert jnp.isnan(lowest_where(speed, jnp.zeros(3, bool)))
