"""Steady-state cornering: closed forms vs the numerical solve, handling diagrams, semi-direct."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jaxmoto

P = jaxmoto.weir_125cc()
VARIED = ["a", "b", "c1", "t", "eps", "k", "h1", "h2", "m1", "m2", "Ca1", "Ca2", "Cg1", "Cg2",
          "iyy1", "iyy2", "iyy3", "xi", "hb", "H", "j", "Z1", "Ix", "Iz", "Ixx1", "Izz1", "B"]  # fmt: skip

factors = st.lists(st.floats(0.7, 1.3), min_size=len(VARIED), max_size=len(VARIED))


def design(fs):
    p = P.replace(**{k: getattr(P, k) * f for k, f in zip(VARIED, fs, strict=True)})
    return p if int(jaxmoto.validity(p)) == 0 else None


def away_from_poles(p, U, control):
    cc = jaxmoto.yeh_chen.curvature_coefficients(p)
    den = 1 + float(cc.P1 if control == "fixed" else cc.P2) * U**2
    return abs(den) > 0.05


@settings(max_examples=25, deadline=None)
@given(fs=factors, U=st.floats(1.0, 45.0))
def test_fixed_control_closed_forms_equal_the_numerical_steady_state(fs, U):
    p = design(fs)
    # assume(), not an early return: hypothesis then fails the test if it finds too few usable examples.
    assume(p is not None and away_from_poles(p, U, "fixed"))
    g = jaxmoto.yeh_chen.steady_state(p, U, "fixed")
    t = {k: float(v) for k, v in jaxmoto.yeh_chen.fixed_control_terms(p, U).items()}
    den = t["denominator"]
    # Closed forms and the LAPACK solve of the 3x3 steady system agree to round-off; rtol 1e-9
    # leaves room for the conditioning near (but not at) the poles.
    for inp, k in (("delta", "1"), ("theta", "2")):
        assert float(g[inp]["curvature"]) == pytest.approx(t["r" + k] / den, rel=1e-9, abs=1e-12)
        assert float(g[inp]["roll"]) == pytest.approx(t["phi" + k] / den, rel=1e-9, abs=1e-12)
        assert float(g[inp]["sideslip"]) == pytest.approx(t["beta" + k] / den, rel=1e-9, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(fs=factors, U=st.floats(1.0, 45.0))
def test_free_control_closed_forms_equal_the_numerical_steady_state(fs, U):
    p = design(fs)
    # assume(), not an early return: hypothesis then fails the test if it finds too few usable examples.
    assume(p is not None and away_from_poles(p, U, "free"))
    g = jaxmoto.yeh_chen.steady_state(p, U, "free")
    t = {k: float(v) for k, v in jaxmoto.yeh_chen.free_control_terms(p, U).items()}
    den = t["denominator"]
    for inp, k in (("tau", "3"), ("theta", "4")):
        scale = max(abs(float(v)) for v in g[inp].values())
        assert float(g[inp]["curvature"]) == pytest.approx(t["r" + k] / den, rel=1e-8, abs=1e-12 * scale)
        assert float(g[inp]["roll"]) == pytest.approx(t["phi" + k] / den, rel=1e-8, abs=1e-12 * scale)
        assert float(g[inp]["sideslip"]) == pytest.approx(t["beta" + k] / den, rel=1e-8, abs=1e-12 * scale)
        assert float(g[inp]["steer"]) == pytest.approx(t["delta" + k] / den, rel=1e-8, abs=1e-12 * scale)


def test_free_control_with_the_steady_steer_reproduces_fixed_control():
    # Section 4.3: with delta taken as the steady output of free control, eqs (5)-(7) hold.
    U = 12.0
    free = jaxmoto.yeh_chen.steady_state(P, U, "free")["tau"]
    fixed = jaxmoto.yeh_chen.steady_state(P, U, "fixed")["delta"]
    for out in ("curvature", "roll", "sideslip"):
        assert float(free[out]) == pytest.approx(float(fixed[out]) * float(free["steer"]), rel=1e-10)


def test_closed_form_zero_speeds_match_the_numerical_gains():
    U0 = jaxmoto.yeh_chen.roll_ratio_zero_speed(P)
    assert abs(float(jaxmoto.yeh_chen.steady_state(P, U0, "fixed")["theta"]["roll"])) < 1e-10
    U1 = jaxmoto.yeh_chen.sideslip_zero_speed(P)
    assert abs(float(jaxmoto.yeh_chen.steady_state(P, U1, "fixed")["delta"]["sideslip"])) < 1e-10


def test_handling_diagram_gap_is_the_input_needed_for_a_turn():
    hd = jaxmoto.yeh_chen.handling_diagram(P, "fixed", speeds=(10.0,), curvature=0.02)
    U, rho = 10.0, 0.02
    ay = U**2 * rho
    y_char = np.interp(ay, hd.lateral_acceleration, hd.characteristic)
    needed = rho - y_char  # read off the diagram: curvature line minus characteristic line
    # The steer alone needed for that turn, times r1, from the steady-state solve.
    delta = rho / float(jaxmoto.yeh_chen.steady_state(P, U, "fixed")["delta"]["curvature"])
    assert needed == pytest.approx(float(jaxmoto.yeh_chen.curvature_coefficients(P).r1) * delta, rel=1e-9)
    # The characteristic line is the line of the critical speed.
    np.testing.assert_allclose(hd.characteristic, hd.critical_lines["fixed"], rtol=1e-12)


def test_free_handling_diagram_has_all_three_critical_lines():
    hd = jaxmoto.yeh_chen.handling_diagram(P, "free")
    assert set(hd.critical_lines) == {"fixed", "free_divergence", "free_oscillatory"}
    assert hd.P == pytest.approx(float(jaxmoto.yeh_chen.curvature_coefficients(P).P2))


def test_semi_direct_steering_gains_are_free_control_twist_gains():
    U = np.array([3.0, 7.0, 12.0])
    out = jaxmoto.yeh_chen.semi_direct_steering(P, U)
    for i, u in enumerate(U):
        g = jaxmoto.yeh_chen.steady_state(P, float(u), "free")["theta"]
        for k in ("curvature", "roll", "sideslip", "steer"):
            assert float(out[k][i]) == pytest.approx(float(g[k]), rel=1e-12)
    assert np.asarray(out["right_turn_theta_sign"]).tolist() == [-1, -1, 1]


def test_steady_state_rejects_bad_input():
    with pytest.raises(ValueError, match="control"):
        jaxmoto.yeh_chen.steady_state(P, 10.0, "locked")
    with pytest.raises(ValueError, match="U = "):
        jaxmoto.yeh_chen.steady_state(P, 0.0, "fixed")
    with pytest.raises(ValueError, match="speeds"):
        jaxmoto.yeh_chen.handling_diagram(P, "fixed", speeds=(10.0, -5.0))


def test_gain_is_infinite_exactly_at_the_critical_speed_only_in_the_closed_form():
    Uc = jaxmoto.critical_speeds(P)["fixed"]
    den = float(jaxmoto.yeh_chen.fixed_control_terms(P, Uc)["denominator"])
    assert abs(den) < 1e-12
    assert math.isfinite(float(jaxmoto.yeh_chen.fixed_control_terms(P, 10.0)["denominator"]))
    # The numerical solve sees the pole too: either side of U_c the curvature gain is huge and
    # changes sign (1 + P1 U^2 passes through zero), unlike at 10 m/s (0.88 1/m per rad).
    below, above = (
        float(jaxmoto.yeh_chen.steady_state(P, Uc * f, "fixed")["delta"]["curvature"]) for f in (1 - 1e-7, 1 + 1e-7)
    )
    assert min(abs(below), abs(above)) > 1e5 and below * above < 0
