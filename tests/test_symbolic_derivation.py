"""Independent symbolic cross-check of jaxmoto's equations of motion (Kane's method).

What is derived
---------------
``tests/symbolic_motorcycle.py`` rebuilds the Yeh & Chen (1990) motorcycle from its
geometric description alone -- it never reads :mod:`jaxmoto.yeh_chen.equations` -- with
:mod:`sympy.physics.mechanics`:

* frames N (inertial, z down) -> E (yaw psi, ``w_E = r N.z``) -> R (roll phi about the ground
  line through O) -> T (constant twist theta about R.x through the point at height hb) -> F
  (steer delta about the raked steering axis ``s = sin(eps) T.x + cos(eps) T.z``);
* O moves with ``U E.x + v E.y`` (U prescribed); the rear and front frames carry their mass
  centres and central inertia dyadics, the two wheels and the engine flywheel are massless
  spin rotors (``-U/Rr``, ``-xi U/Rr``, ``-U/Rf`` about their axles);
* the tyre contacts are the lowest points of the wheel discs (exact, nonlinear); the side
  forces are linear in the camber ``n . N.z`` and in the slip angle (heading of the wheel's
  ground line minus the lateral velocity of the *geometric* contact point over U); normal
  forces ``Z1`` (independent symbol) and ``Z2 = -(m1 + m2) g - Z1``; gravity; steering torque
  and damper about s with reactions on the rear frame;
* Kane's equations ``Fr + Fr* = 0`` for the generalised speeds ``(v, r, phi', delta')``
  with full nonlinear 3-D kinematics (partial velocities of the body-fixed points coincident
  with the force application points), then a first-order Taylor expansion about straight
  running (``q = u = u' = theta = tau = 0``).

jaxmoto writes each row as ``-(Fr + Fr*)`` (inertia terms positive), so the symbolic
matrices here are those of ``-(Fr + Fr*)``:  ``M w' + C w + K q = F u`` with
``w = (v, r, phi', delta')``, ``q = (phi, delta)``, ``u = (tau, theta)``.  Fixed control is
the first three rows with delta a constant input: its input columns are
``(-K[:, delta], F[:, theta])``.  The comparisons are at Table 1 and at random designs, all
made geometrically consistent with :func:`jaxmoto.yeh_chen.consistent` on ``H, j, c1`` (in the symbolic
model these are not independent: H is the combined mass-centre height, ``j = hb - h1`` and c1
is fixed by k, a, h1, eps and the normal trail t).

Why rtol = 1e-10
----------------
Both sides are float64 evaluations of the same rational-trigonometric functions of the
parameters (sums of a few dozen products of sines, cosines and parameters, nothing
ill-conditioned); evaluated in a different order their round-off differs by ~1e-14
relative (observed: <= 1e-13 over all the cases below).  A modelling
error -- a missing term, a wrong sign, a misplaced length -- changes a coefficient at the
1e-4 level or more even for the smallest terms (the spin inertias, the steering damper), so
1e-10 separates the two by many orders of magnitude.  Entries that are exactly zero on
either side (e.g. the lateral-row roll-rate coefficient, which the symbolic evaluation gives
as ~1e-14 N s of cancelled round-off) are compared with an absolute tolerance of 1e-10 times
the largest magnitude in that matrix row; every entry also gets a floor of 1e-12 times that
row scale, so a true zero that both sides give as different round-off (~1e-14 of the row)
passes, while a missing term (>= 1e-6 of the row) still fails.  The state and input matrices involve a solve with
the 4x4 mass matrix (condition number ~1e3), which still leaves round-off far below 1e-10.
"""

from __future__ import annotations

import numpy as np
import pytest
import symbolic_motorcycle as sym
import sympy as sm

import jaxmoto
from jaxmoto.yeh_chen.params import WEIR_125CC

RTOL = 1e-10
DERIVED = ("H", "j", "c1")
FREE_ROWS = ("lateral", "yaw", "roll", "steer")
SEEDS = (0, 1, 2, 3)
SPEEDS = (1.0, 7.3, 26.0, 40.0)


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def kane():
    """The symbolic derivation (done once per session; a few seconds)."""
    return sym.derive()


@pytest.fixture(scope="module")
def kane_numeric(kane):
    """Lambdified linear coefficient matrices of the Kane derivation."""
    return sym.numeric_matrices()


def random_design(seed: int) -> dict[str, float]:
    """Table 1 with every value scaled by a factor in [0.7, 1.3] (made consistent later).

    The signs of Ixz and xi (allowed either sign) are drawn at random; the steering damper,
    zero in Table 1, gets a value in [0.5, 5] N m s/rad so that its coefficient is checked.
    Ix Iz > Ixz^2 holds for every draw (worst case 149 > 81).
    """
    rng = np.random.default_rng(seed)
    values = {n: v * rng.uniform(0.7, 1.3) for n, v in WEIR_125CC.items()}
    values["Ixz"] *= rng.choice([-1.0, 1.0])
    values["xi"] *= rng.choice([-1.0, 1.0])
    values["B"] = rng.uniform(0.5, 5.0)
    assert values["Ix"] * values["Iz"] > values["Ixz"] ** 2
    return values


def consistent_params(values: dict[str, float]) -> jaxmoto.yeh_chen.Params:
    return jaxmoto.yeh_chen.consistent(jaxmoto.weir_125cc(**values), fields=DERIVED)


def as_floats(p: jaxmoto.yeh_chen.Params) -> dict[str, float]:
    return {n: float(v) for n, v in p.to_dict().items()}


def table_1_params() -> jaxmoto.yeh_chen.Params:
    return consistent_params(dict(WEIR_125CC))


PARAMS = {"table1": table_1_params()} | {f"seed{seed}": consistent_params(random_design(seed)) for seed in SEEDS}
TABLE_1_CASES = [("table1", U) for U in SPEEDS]
RANDOM_CASES = [(f"seed{seed}", U) for seed in SEEDS for U in SPEEDS]


# ----------------------------------------------------------------------------- helpers


def assert_coefficients_match(actual, expected, what: str, rows=None, cols=None, sides=("jaxmoto", "Kane")):
    """Entry-wise rtol 1e-10; exactly-zero entries get atol 1e-10 * max |row|, every entry a
    floor of 1e-12 * max |row| (round-off of a true zero); ``sides`` name the two in messages."""
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    row_scale = np.maximum(np.abs(actual), np.abs(expected)).max(axis=1, keepdims=True)
    exact_zero = (actual == 0.0) | (expected == 0.0)
    tol = np.where(exact_zero, RTOL * row_scale, np.maximum(RTOL * np.abs(expected), 1e-12 * row_scale))
    err = np.abs(actual - expected)
    bad = np.argwhere(err > tol)
    if bad.size:
        lines = []
        for i, j in bad:
            ri = rows[i] if rows else i
            cj = cols[j] if cols else j
            rel = err[i, j] / max(abs(expected[i, j]), 1e-300)
            lines.append(
                f"  {what}[{ri}, {cj}]: {sides[0]} {actual[i, j]!r}, {sides[1]} {expected[i, j]!r}, "
                f"rel. difference {rel:.3e}"
            )
        pytest.fail(f"{what}: {len(bad)} coefficient(s) differ ({sides[0]} vs {sides[1]})\n" + "\n".join(lines))


def kane_free(kane_numeric, p, U):
    return kane_numeric(as_floats(p), U)


def kane_fixed(S):
    """Fixed control from the free-control Kane matrices: delta becomes an input."""
    return {
        "M": S["M"][:3, :3],
        "C": S["C"][:3, :3],
        "K": S["K"][:3, :1],
        "F": np.column_stack([-S["K"][:3, 1], S["F"][:3, 1]]),
    }


# states: fixed (v, r, phi, phi'), free (v, r, phi, phi', delta, delta')
LAYOUT = {
    "fixed": dict(w_idx=[0, 1, 3], q_idx=[2], rates={2: 3}, n=4),
    "free": dict(w_idx=[0, 1, 3, 5], q_idx=[2, 4], rates={2: 3, 4: 5}, n=6),
}


def kane_state_space(S, control):
    L = LAYOUT[control]
    mats = S if control == "free" else kane_fixed(S)
    n = L["n"]
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    w, q = L["w_idx"], L["q_idx"]
    A[np.ix_(w, w)] = -np.linalg.solve(mats["M"], mats["C"])
    A[np.ix_(w, q)] = -np.linalg.solve(mats["M"], mats["K"])
    B[w, :] = np.linalg.solve(mats["M"], mats["F"])
    for qi, wi in L["rates"].items():
        A[qi, wi] = 1.0
    return A, B


# ------------------------------------------------------- the derivation's own sanity


def test_kane_derivation_has_straight_running_as_an_equilibrium(kane):
    # With Z2 = -(m1 + m2) g - Z1 the upright, straight-running state balances exactly.
    assert kane["const"] == sm.zeros(4, 1)


def test_kane_linear_equations_do_not_depend_on_the_unconstrained_inertias(kane):
    # The rear frame's Iy and the front frame's inertia about F.y are pitch inertias: a
    # model without pitch must not see them.
    extra = set(kane["extra_inertias"])
    for name in ("M", "C", "K", "F", "F_delta"):
        assert not (kane[name].free_symbols & extra), name


def test_kane_linear_equations_do_not_depend_on_the_heading(kane_numeric):
    values = as_floats(table_1_params())
    ref = kane_numeric(values, 12.0, psi=0.0)
    turned = kane_numeric(values, 12.0, psi=2.1, Iy2=37.0, Iyy1=-5.0)
    for name in ("M", "C", "K", "F"):
        assert_coefficients_match(turned[name], ref[name], f"{name}(psi=2.1)", sides=("Kane psi=2.1", "Kane psi=0"))


@pytest.mark.parametrize("seed", SEEDS)
def test_kane_mass_matrix_is_symmetric_positive_definite(kane_numeric, seed):
    M = kane_numeric(as_floats(consistent_params(random_design(seed))), 10.0)["M"]
    assert_coefficients_match(M, M.T, "M - M^T", sides=("Kane M", "Kane M^T"))
    assert np.all(np.linalg.eigvalsh(M) > 0)


# --------------------------------------------------------------- jaxmoto against Kane


def check_free_control(kane_numeric, label, U):
    p = PARAMS[label]
    S = kane_free(kane_numeric, p, U)
    eom = jaxmoto.yeh_chen.equations_of_motion(p, U, "free")
    w = ("v", "r", "phi'", "delta'")
    cols = {"M": w, "C": w, "K": ("phi", "delta"), "F": ("tau", "theta")}
    for name in ("M", "C", "K", "F"):
        assert_coefficients_match(getattr(eom, name), S[name], f"free {name} ({label}, U={U})", FREE_ROWS, cols[name])


def check_fixed_control(kane_numeric, label, U):
    p = PARAMS[label]
    S = kane_fixed(kane_free(kane_numeric, p, U))
    eom = jaxmoto.yeh_chen.equations_of_motion(p, U, "fixed")
    w = ("v", "r", "phi'")
    cols = {"M": w, "C": w, "K": ("phi",), "F": ("delta", "theta")}
    for name in ("M", "C", "K", "F"):
        assert_coefficients_match(
            getattr(eom, name),
            S[name],
            f"fixed {name} ({label}, U={U})",
            FREE_ROWS[:3],
            cols[name],
        )


def check_state_space(kane_numeric, label, U, control):
    p = PARAMS[label]
    A_kane, B_kane = kane_state_space(kane_free(kane_numeric, p, U), control)
    states, inputs = jaxmoto.yeh_chen.STATES[control], jaxmoto.yeh_chen.INPUTS[control]
    assert_coefficients_match(
        jaxmoto.state_matrix(p, U, control),
        A_kane,
        f"{control} A ({label}, U={U})",
        states,
        states,
    )
    assert_coefficients_match(
        jaxmoto.yeh_chen.input_matrix(p, U, control),
        B_kane,
        f"{control} B ({label}, U={U})",
        states,
        inputs,
    )


@pytest.mark.parametrize("label, U", TABLE_1_CASES)
def test_free_control_coefficients_match_kane_derivation_at_table_1(kane_numeric, label, U):
    check_free_control(kane_numeric, label, U)


@pytest.mark.parametrize("label, U", RANDOM_CASES)
def test_free_control_coefficients_match_kane_derivation_at_random_designs(kane_numeric, label, U):
    check_free_control(kane_numeric, label, U)


@pytest.mark.parametrize("label, U", TABLE_1_CASES)
def test_fixed_control_coefficients_match_kane_derivation_at_table_1(kane_numeric, label, U):
    check_fixed_control(kane_numeric, label, U)


@pytest.mark.parametrize("label, U", RANDOM_CASES)
def test_fixed_control_coefficients_match_kane_derivation_at_random_designs(kane_numeric, label, U):
    check_fixed_control(kane_numeric, label, U)


@pytest.mark.parametrize("control", ("fixed", "free"))
@pytest.mark.parametrize("label, U", TABLE_1_CASES + RANDOM_CASES)
def test_state_and_input_matrices_match_kane_derivation(kane_numeric, label, U, control):
    check_state_space(kane_numeric, label, U, control)
