"""What Yeh & Chen (1990) report for Table 1, pinned (sections 3.2, 4.2, 4.5, 5).

The paper gives its numbers in prose rounded to the integer (U_c "about 26 m/s", free control
stable "6-8 m/s", roll ratio zero "at about 7.5 m/s", lateral ratio extreme "about at 16 m/s")
or to one significant digit (curvature ratio "about 0.07"), read off its figures.  Each
tolerance below is half a unit of the last digit the paper quotes, unless stated.  These
values come from the paper; the numbers our code gives are printed by the main job.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

import jaxmoto
from jaxmoto import StabilityClass as S

P = jaxmoto.weir_125cc()


@pytest.fixture(scope="module")
def crit():
    return jaxmoto.critical_speeds(P)


def gain(U, control, inp, out):
    return float(jaxmoto.yeh_chen.steady_state(P, U, control)[inp][out])


def test_fixed_control_is_oversteer():
    assert float(jaxmoto.yeh_chen.curvature_coefficients(P).P1) < 0  # eq (9c)


def test_fixed_control_critical_speed_is_about_26_m_per_s(crit):
    assert crit["fixed"] == pytest.approx(26.0, abs=0.5)


@pytest.mark.parametrize("U", [1.0, 5.0, 10.0, 15.0, 20.0, 25.0])
def test_fixed_control_is_divergent_below_the_critical_speed(U, crit):
    assert U < crit["fixed"]
    assert jaxmoto.classify(P, U, "fixed") == S.DIVERGENT


@pytest.mark.parametrize("U", [27.0, 30.0, 40.0, 50.0])
def test_fixed_control_is_stable_above_the_critical_speed(U, crit):
    assert jaxmoto.classify(P, U, "fixed") == S.STABLE


@pytest.mark.parametrize("inp", ["delta", "theta"])
def test_positive_steer_or_twist_turns_right_below_and_left_above_critical_speed(inp, crit):
    Uc = crit["fixed"]
    assert all(gain(U, "fixed", inp, "curvature") > 0 for U in np.linspace(1, Uc - 0.5, 12))
    assert all(gain(U, "fixed", inp, "curvature") < 0 for U in np.linspace(Uc + 0.5, 50, 12))


def test_motorcycle_rolls_toward_the_centre_of_a_steered_turn():
    # Fig 3 and 4 (plotted from a few m/s up): roll and curvature have the same sign.  Below
    # about 0.7 m/s the steer-induced normal-load moment t Z1 - m1 g c1 dominates, so the
    # check starts at 1 m/s.
    for U in np.linspace(1.0, 50.0, 60):
        if abs(U - jaxmoto.critical_speeds(P)["fixed"]) > 0.2:
            c, r = gain(U, "fixed", "delta", "curvature"), gain(U, "fixed", "delta", "roll")
            assert np.sign(c) == np.sign(r), U


def test_steady_sideslip_changes_sign_with_speed():
    signs = {np.sign(gain(U, "fixed", "delta", "sideslip")) for U in np.linspace(1, 50, 50)}
    assert signs == {-1.0, 1.0}


def test_curvature_response_ratio_is_speed_independent_and_about_0_07():
    ratios = [gain(U, "fixed", "theta", "curvature") / gain(U, "fixed", "delta", "curvature")
              for U in (2.0, 10.0, 20.0, 35.0, 50.0)]  # fmt: skip
    # Independent of speed to round-off: r2/r1 in eq (5) does not contain U.
    assert np.ptp(ratios) < 1e-9
    assert ratios[0] == pytest.approx(0.07, abs=0.005)


def test_curvature_ratio_is_close_to_the_mean_camber_to_cornering_stiffness_ratio():
    ratio = gain(10.0, "fixed", "theta", "curvature") / gain(10.0, "fixed", "delta", "curvature")
    mean = 0.5 * (P.Cg1 / P.Ca1 + P.Cg2 / P.Ca2)
    # "close to the average": within 5 % (here 2 %).
    assert ratio == pytest.approx(mean, rel=0.05)


def test_roll_response_ratio_is_zero_at_about_7_5_m_per_s():
    def ratio(U):
        return gain(U, "fixed", "theta", "roll") / gain(U, "fixed", "delta", "roll")

    U0 = brentq(ratio, 3.0, 12.0, xtol=1e-10)
    assert U0 == pytest.approx(7.5, abs=0.5)


def test_lateral_response_ratio_is_extreme_at_about_16_m_per_s():
    U = np.linspace(2.0, 25.0, 231)  # 0.1 m/s: five times finer than the tolerance
    ratio = [abs(gain(u, "fixed", "theta", "sideslip") / gain(u, "fixed", "delta", "sideslip")) for u in U]
    assert U[int(np.argmax(ratio))] == pytest.approx(16.0, abs=0.5)


def test_free_control_is_stable_only_between_about_6_and_8_m_per_s(crit):
    intervals = jaxmoto.stable_intervals(P, "free", (0.5, 40.0))
    assert len(intervals) == 1
    lo, hi = intervals[0]
    assert lo == pytest.approx(6.0, abs=0.5) and hi == pytest.approx(8.0, abs=0.5)
    assert lo == pytest.approx(crit["free_oscillatory"], abs=1e-9)
    assert hi == pytest.approx(crit["free_divergence"], abs=1e-9)


@pytest.mark.parametrize("U", [1.0, 2.0, 3.0, 5.0, 5.8])
def test_free_control_is_oscillatory_below_u_c_double_prime(U):
    # Fig 10 starts at a few m/s; below about 0.6 m/s the unstable pair becomes two real
    # eigenvalues (the tyre forces, proportional to 1/U, dominate), which is not a boundary.
    assert jaxmoto.classify(P, U, "free") == S.OSCILLATORY


@pytest.mark.parametrize("U", [8.3, 10.0, 20.0, 30.0, 40.0])
def test_free_control_is_divergent_above_u_c_prime(U):
    assert jaxmoto.classify(P, U, "free") == S.DIVERGENT


def test_free_control_critical_speed_is_below_fixed_control_case_a(crit):
    assert crit["free_divergence"] < crit["fixed"]
    assert jaxmoto.yeh_chen.strategy_case(P) == "A"


def test_r3_and_r4_are_negative():
    cc = jaxmoto.yeh_chen.curvature_coefficients(P)
    assert float(cc.r3) < 0 and float(cc.r4) < 0


@pytest.mark.parametrize("inp", ["tau", "theta"])
def test_positive_torque_or_twist_turns_left_below_u_c_prime(inp, crit):
    for U in np.linspace(0.5, crit["free_divergence"] - 0.1, 15):
        assert gain(U, "free", inp, "curvature") < 0


def test_free_control_responses_go_to_infinity_at_u_c_prime(crit):
    U = crit["free_divergence"]
    assert abs(gain(U * (1 - 1e-7), "free", "theta", "curvature")) > 1e5


def test_roll_gain_from_twist_is_large_in_the_free_control_stable_range(crit):
    lo, hi = crit["free_oscillatory"], crit["free_divergence"]
    free = [abs(gain(U, "free", "theta", "roll")) for U in np.linspace(lo, hi - 0.01, 40)]
    fixed = [abs(gain(U, "fixed", "theta", "roll")) for U in np.linspace(lo, hi - 0.01, 40)]
    # "Large": a twist gives a roll angle several times larger (> 5 rad/rad), and far larger
    # than the same twist under fixed control.
    assert min(free) > 5.0
    assert min(free) > 50 * max(fixed)


def test_semi_direct_steering_needs_a_counter_clockwise_twist_for_a_right_turn(crit):
    U = np.linspace(0.5, crit["free_divergence"] - 0.05, 30)
    out = jaxmoto.yeh_chen.semi_direct_steering(P, U)
    assert np.all(np.asarray(out["right_turn_theta_sign"]) == -1)


def test_eq_13_oversteer_condition_reduces_to_the_cars():
    # Eq (13): with Cg2/Ca2 = Cg1/Ca1 and m1 -> 0, P1 < 0 iff b/Ca1 < a/Ca2 (the car's
    # condition with a, b measured from the mass centre).  P1 then equals M (b/Ca1 - a/Ca2)/l^2
    # exactly; m1 = 1e-9 kg leaves a relative error of order m1/m2 ~ 1e-11.
    rng = np.random.default_rng(13)
    for _ in range(20):
        a, b = rng.uniform(0.5, 1.2), rng.uniform(0.2, 0.8)
        Ca1, Ca2 = rng.uniform(5e3, 2e4, 2)
        Cg1 = rng.uniform(300, 1200)
        p = jaxmoto.weir_125cc(a=a, b=b, Ca1=Ca1, Ca2=Ca2, Cg1=Cg1, Cg2=Cg1 * Ca2 / Ca1, m1=1e-9)
        P1 = float(jaxmoto.yeh_chen.curvature_coefficients(p).P1)
        M, l = p.m1 + p.m2, a + b
        assert P1 == pytest.approx(M * (b / Ca1 - a / Ca2) / l**2, rel=1e-8)
        assert (P1 < 0) == (b * Ca2 < a * Ca1)


def test_eq_12_oversteer_condition_with_equal_tyre_ratios_includes_the_front_mass():
    # Eq (11)-(12): with Cg2/Ca2 = Cg1/Ca1, P1 = [(M b + m1 k)/Ca1 - (M a - m1 k)/Ca2] / l^2.
    p = jaxmoto.weir_125cc(Cg2=P.Cg1 * P.Ca2 / P.Ca1)
    M, l = p.m1 + p.m2, p.a + p.b
    expected = ((M * p.b + p.m1 * p.k) / p.Ca1 - (M * p.a - p.m1 * p.k) / p.Ca2) / l**2
    assert float(jaxmoto.yeh_chen.curvature_coefficients(p).P1) == pytest.approx(expected, rel=1e-12)
