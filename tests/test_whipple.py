"""The Whipple bicycle benchmark (jaxmoto.whipple) against Meijaard et al. (2007).

Published values: J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, Proc. R. Soc.
A 463 (2007) 1955-1982: the coefficient matrices of section 4 / eq. (A 23), the eigenvalues of
Table 2 and the weave and capsize speeds, all printed to 14 decimal places.

Tolerances
----------
* Coefficient matrices: the published entries are rounded to 14 decimals (error <= 5e-15) and
  our float64 evaluation of Appendix A's sums of products differs from theirs by a few ulp of
  the largest intermediate (~100, so ~1e-14).  ``atol = 1e-12`` (plus ``rtol = 1e-12`` for the
  80 kg m^2 entry) leaves a margin of ~100 and is still ~1e-11 of the smallest nonzero entry, far
  below any modelling error (a wrong term changes an entry at the 1e-3 level or more).
* Eigenvalues: the state matrix has entries up to ~300 1/s^2 and well-separated eigenvalues,
  so LAPACK's error is ~ eps ||A|| ~ 1e-13 1/s; with the 5e-15 rounding of the table,
  ``atol = 1e-11`` 1/s.
* Critical speeds: 1e-8 m/s (absolute), as specified for the survey engine's outside check;
  the regula falsi resolves them to ~1e-14 m/s and the published values carry 14 decimals.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmoto
from jaxmoto import StabilityClass, Validity
from jaxmoto import whipple as W

PUBLISHED = {
    "M": [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]],
    "C1": [[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]],
    "K0": [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]],
    "K2": [[0.0, 76.59734589573222], [0.0, 2.65431523794604]],
}
WEAVE_SPEED = 4.29238253634111  # m/s, Meijaard et al. (2007)
CAPSIZE_SPEED = 6.02426201538837  # m/s
#: Table 2 at v = 5 m/s: capsize, the weave pair and castering, by decreasing real part.
EIGENVALUES_5 = np.array(
    [
        -0.32286642900409,
        -0.77534188219585 + 4.46486771378823j,
        -0.77534188219585 - 4.46486771378823j,
        -14.07838969279822,
    ]
)
#: Table 2 at v = 0: the larger of the two real +/- pairs (the inverted-pendulum modes).
EIGENVALUE_0 = 5.53094371765393
MATRIX_ATOL, MATRIX_RTOL = 1e-12, 1e-12
EIG_ATOL = 1e-11  # 1/s
SPEED_ATOL = 1e-8  # m/s


@pytest.fixture(scope="module")
def bench():
    return W.meijaard_2007()


def batch(p: W.WhippleParams, n: int) -> W.WhippleParams:
    """Broadcast every leaf to shape (n,) float64, as the survey engine hands designs to vmap."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x, dtype=jnp.float64), (n,)), p)


# ------------------------------------------------------------------ published values


@pytest.mark.parametrize("name", ["M", "C1", "K0", "K2"])
def test_canonical_matrices_match_published_benchmark(bench, name):
    actual = np.asarray(getattr(W.canonical_matrices(bench), name))
    np.testing.assert_allclose(actual, PUBLISHED[name], rtol=MATRIX_RTOL, atol=MATRIX_ATOL, err_msg=name)


def test_eigenvalues_at_5_m_per_s_match_table_2(bench):
    np.testing.assert_allclose(np.asarray(W.eigenvalues(bench, 5.0)), EIGENVALUES_5, rtol=0, atol=EIG_ATOL)


def test_eigenvalues_at_rest_are_real_plus_minus_pairs_including_table_2_value(bench):
    lam = np.asarray(W.eigenvalues(bench, 0.0))
    # At v = 0 the system is M q'' + g K0 q = 0: conservative, so eigenvalues are +/- pairs,
    # here real (the upright bicycle falls over like an inverted pendulum).
    np.testing.assert_allclose(lam.imag, 0.0, atol=EIG_ATOL)
    np.testing.assert_allclose(np.sort(lam.real), -np.sort(lam.real)[::-1], atol=EIG_ATOL)
    np.testing.assert_allclose(lam.real[[0, -1]], [EIGENVALUE_0, -EIGENVALUE_0], atol=EIG_ATOL)


def test_critical_speeds_match_published_weave_and_capsize_speeds(bench):
    speeds = W.critical_speeds(bench)
    assert set(speeds) == {"weave", "capsize"}
    assert abs(speeds["weave"] - WEAVE_SPEED) < SPEED_ATOL
    assert abs(speeds["capsize"] - CAPSIZE_SPEED) < SPEED_ATOL


def test_benchmark_is_stable_exactly_between_weave_and_capsize_speeds(bench):
    (interval,) = W.stable_intervals(bench)
    np.testing.assert_allclose(interval, (WEAVE_SPEED, CAPSIZE_SPEED), rtol=0, atol=SPEED_ATOL)
    weave, capsize = W.stability_boundaries(bench)
    assert (weave.kind, weave.destabilising) == ("oscillatory", False)
    assert (capsize.kind, capsize.destabilising) == ("divergence", True)


@pytest.mark.parametrize(
    ("v", "expected"),
    [
        (3.0, StabilityClass.OSCILLATORY),  # weave unstable below the weave speed
        (5.0, StabilityClass.STABLE),
        (8.0, StabilityClass.DIVERGENT),  # capsize unstable above the capsize speed
    ],
)
def test_classify_follows_the_published_stability_regions(bench, v, expected):
    assert W.classify(bench, v) == expected


def test_critical_speeds_are_nan_when_outside_the_speed_range(bench):
    speeds = W.critical_speeds(bench, speed_range=(0.5, 4.0))
    assert math.isnan(speeds["weave"]) and math.isnan(speeds["capsize"])


# ---------------------------------------------------------- structure and consistency


@pytest.mark.parametrize("v", [0.0, 1.0, 4.3, 5.0, 9.0])
def test_jnp_eigenvalues_equal_numpy_eigvals_of_the_state_matrix(bench, v):
    A = np.asarray(W.state_matrix(bench, v))
    expected = np.linalg.eigvals(A)
    expected = expected[np.lexsort((-expected.imag, -expected.real))]
    np.testing.assert_allclose(np.asarray(W.eigenvalues(bench, v)), expected, rtol=0, atol=EIG_ATOL)


def test_state_space_kernel_is_the_first_order_form_of_the_canonical_equations(bench):
    v = 3.7
    A, B = W.state_space_kernel(bench, v)
    M, C1, K0, K2 = (np.asarray(m) for m in W.canonical_matrices(bench))
    A, B = np.asarray(A), np.asarray(B)
    assert A.shape == (4, 4) and B.shape == (4, 2)
    # States (phi, delta, phi', delta'): the angles' derivatives are the rates ...
    np.testing.assert_array_equal(A[:2], np.hstack([np.zeros((2, 2)), np.eye(2)]))
    np.testing.assert_array_equal(B[:2], 0.0)
    # ... and M times the acceleration rows reproduces the canonical equation.
    np.testing.assert_allclose(M @ A[2:, :2], -(9.81 * K0 + v**2 * K2), atol=1e-12)
    np.testing.assert_allclose(M @ A[2:, 2:], -v * C1, atol=1e-12)
    np.testing.assert_allclose(M @ B[2:], np.eye(2), atol=1e-12)


def test_vmap_over_speeds_equals_single_point_calls(bench):
    speeds = jnp.linspace(0.0, 10.0, 7)
    batch_A = jax.vmap(lambda v: W.state_matrix(bench, v))(speeds)
    batch_eig = jax.vmap(lambda v: W.eigenvalues(bench, v))(speeds)
    for i, v in enumerate(np.asarray(speeds)):
        np.testing.assert_allclose(batch_A[i], W.state_matrix(bench, float(v)), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(batch_eig[i], W.eigenvalues(bench, float(v)), rtol=0, atol=EIG_ATOL)


def test_stability_boundaries_vmapped_over_designs_match_critical_speeds(bench):
    designs = batch(W.meijaard_2007(c=np.array([0.08, 0.06])), 2)
    # Jitted and vmapped, as the survey engine runs it: under a transformation the generic
    # single-point function returns its (speed, kind, direction) arrays.
    speed, _, direction = jax.jit(jax.vmap(lambda p: jaxmoto.stability_boundaries(p, speed_range=(0.5, 10.0))))(designs)
    assert speed.shape == (2, 8)
    for i, c in enumerate((0.08, 0.06)):
        crit = W.critical_speeds(bench.replace(c=c))
        np.testing.assert_allclose(speed[i, :2], [crit["weave"], crit["capsize"]], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(direction[i, :2], [-1, 1])
    np.testing.assert_allclose(speed[0, :2], [WEAVE_SPEED, CAPSIZE_SPEED], rtol=0, atol=SPEED_ATOL)


def test_parameters_table_lists_every_field_in_order(bench):
    fields = tuple(f.name for f in dataclasses.fields(W.WhippleParams))
    assert W.PARAMETER_NAMES == fields == tuple(bench.to_dict())
    assert len(fields) == 26  # Table 1, gravity included
    assert {info.constraint for info in W.PARAMETERS} <= {"positive", "nonnegative", "rake", "any"}
    assert bench.replace(c=0.1).c == 0.1 and bench.c == 0.08


# ------------------------------------------------------------------- input checking


def test_unknown_override_or_replace_name_is_type_error_naming_it(bench):
    with pytest.raises(TypeError, match="'trial'"):
        W.meijaard_2007(trial=0.08)
    with pytest.raises(TypeError, match="'m_B'"):
        bench.replace(m_B=80.0)


def test_float32_parameter_or_speed_is_type_error(bench):
    with pytest.raises(TypeError, match=r"p\.mB has dtype float32"):
        W.state_matrix(bench.replace(mB=np.float32(85.0)), 5.0)
    with pytest.raises(TypeError, match="U has dtype float32"):  # the generic API names the speed U
        W.eigenvalues(bench, np.float32(5.0))


def test_negative_mass_is_value_error_naming_it(bench):
    with pytest.raises(ValueError, match=r"mB = -85\.0 kg") as err:
        W.eigenvalues(bench.replace(mB=-85.0), 5.0)
    assert "mR" not in str(err.value)  # only the offending mass is named
    with pytest.raises(ValueError, match="mF"):
        W.canonical_matrices(bench.replace(mF=-3.0))


def test_negative_speed_and_bad_inertia_tensor_are_value_errors_naming_them(bench):
    with pytest.raises(ValueError, match=r"U = -1\.0 m/s must be finite and >= 0"):
        W.classify(bench, -1.0)
    with pytest.raises(ValueError, match=r"IBxz = 6\.0"):
        W.state_matrix(bench.replace(IBxz=6.0), 5.0)


@pytest.mark.parametrize(
    ("overrides", "v", "code"),
    [
        ({}, 5.0, Validity.VALID),
        ({}, 0.0, Validity.VALID),  # no tyres: standing still is a valid speed here
        ({"zB": math.nan}, 5.0, Validity.NONFINITE),
        ({}, math.inf, Validity.NONFINITE),
        ({"mH": -4.0}, 5.0, Validity.NONPOSITIVE_MASS),
        ({"IFyy": -0.1}, 5.0, Validity.NONPOSITIVE_INERTIA),
        ({"mR": 0.0, "IRxx": 0.0, "IRyy": 0.0}, 5.0, Validity.VALID),  # a massless rear wheel
        ({"rR": 0.0, "IRyy": 0.0}, 5.0, Validity.VALID),  # a skate: no radius, no spin
        ({"rR": 0.0}, 5.0, Validity.NONPOSITIVE_LENGTH),  # ... but a spinning one is not physical
        ({"rR": -0.3}, 5.0, Validity.NONPOSITIVE_LENGTH),
        ({"w": 0.0}, 5.0, Validity.NONPOSITIVE_LENGTH),
        ({"lam": 1.6}, 5.0, Validity.RAKE_OUT_OF_RANGE),
        ({"IHxz": 0.03}, 5.0, Validity.INERTIA_NOT_POSITIVE_DEFINITE),  # IHxx IHzz < IHxz^2
        ({"g": 0.0}, 5.0, Validity.NONPOSITIVE_GRAVITY),
        ({}, -2.0, Validity.NONPOSITIVE_SPEED),
        ({"mB": -85.0, "g": -9.81}, -2.0, Validity.NONPOSITIVE_MASS),  # lowest code wins
    ],
)
def test_validity_kernel_reports_the_lowest_failing_code(overrides, v, code):
    p = W.meijaard_2007(**overrides)
    assert int(W.validity_kernel(p, v)) == code


def test_validity_kernel_vmaps_over_designs():
    p = batch(W.meijaard_2007(mR=np.array([2.0, -2.0, 2.0]), lam=np.array([0.3, 0.3, -2.0])), 3)
    codes = jax.vmap(W.validity_kernel, in_axes=(0, None))(p, 5.0)
    assert codes.dtype == jnp.int8
    np.testing.assert_array_equal(codes, [Validity.VALID, Validity.NONPOSITIVE_MASS, Validity.RAKE_OUT_OF_RANGE])


def test_importing_whipple_changes_no_global_jax_setting():
    code = (
        "import jax, jaxmoto.whipple; "
        "assert not jax.config.jax_enable_x64; "
        "assert jax.config.jax_numpy_dtype_promotion == 'standard'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


ZERO_CASES = {
    "massless rear wheel": {"mR": 0.0, "IRxx": 0.0, "IRyy": 0.0},
    "massless wheels": {"mR": 0.0, "IRxx": 0.0, "IRyy": 0.0, "mF": 0.0, "IFxx": 0.0, "IFyy": 0.0},
    "rear body a point mass": {"IBxx": 0.0, "IByy": 0.0, "IBzz": 0.0, "IBxz": 0.0},
    "skate rear wheel": {"rR": 0.0, "IRyy": 0.0},
}


@pytest.mark.parametrize("case", sorted(ZERO_CASES))
def test_zero_masses_inertias_and_radii_are_physical_and_the_limit_of_small_ones(case):
    zero = ZERO_CASES[case]
    p = W.meijaard_2007(**zero)
    crit = W.critical_speeds(p)
    # The matrices are polynomial (rational in the radii) in these parameters, so the zero case
    # is the limit of tiny positive ones: 1e-9 of a parameter moves a speed by ~1e-9 m/s.
    # (A skate's limit is a small radius with no spin inertia, which stays zero.)
    tiny = W.meijaard_2007(
        **{k: 0.0 if v == 0.0 and k in ("IRyy", "IFyy") and "rR" in zero else 1e-9 for k, v in zero.items()}
    )
    assert any(math.isfinite(v) for v in crit.values()) or case == "massless wheels", crit
    for k, v in W.critical_speeds(tiny).items():
        assert (math.isnan(v) and math.isnan(crit[k])) or crit[k] == pytest.approx(v, abs=1e-6), k
    # Eigenvalues two independent ways: LAPACK on the state matrix, roots of the polynomial.
    for v in (1.0, 5.0, 9.0):
        lam = np.sort_complex(np.linalg.eigvals(np.asarray(W.state_matrix(p, v))))
        Q = np.asarray(W.WHIPPLE.charpoly_in_speed(p, "free"))
        c = np.polyval(Q[:, ::-1].T, v)[::-1]  # coefficients at speed v, highest power first
        np.testing.assert_allclose(np.sort_complex(np.roots(c)), lam, rtol=1e-7, atol=1e-9)


def test_bicycleparameters_massless_wheel_set_is_now_accepted():
    # BicycleParameters' Tms bicycle has mR = mF = 0 (read by jaxmoto.whipple.read_bicycleparameters).
    p = W.meijaard_2007(mR=0.0, mF=0.0, IRxx=0.0, IRyy=0.0, IFxx=0.0, IFyy=0.0)
    assert int(W.validity_kernel(p, 5.0)) == Validity.VALID
    assert W.classify(p, 5.0) in tuple(StabilityClass)
