"""State-space form of eqs (1)-(4): structure, vmap/jit, and independent cross-checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmoto
from jaxmoto.yeh_chen.params import PARAMETER_NAMES

P = jaxmoto.weir_125cc()
SPEEDS = [0.7, 3.0, 7.0, 15.0, 26.0, 45.0]


@pytest.mark.parametrize(("control", "n"), [("fixed", 4), ("free", 6)])
def test_state_and_input_matrix_shapes_and_names(control, n):
    assert jaxmoto.state_matrix(P, 10.0, control).shape == (n, n)
    assert jaxmoto.yeh_chen.input_matrix(P, 10.0, control).shape == (n, 2)
    assert len(jaxmoto.yeh_chen.STATES[control]) == n and len(jaxmoto.yeh_chen.INPUTS[control]) == 2


@pytest.mark.parametrize("control", ["fixed", "free"])
def test_angle_rows_of_the_state_matrix_are_their_rates(control):
    A = np.asarray(jaxmoto.state_matrix(P, 10.0, control))
    names = jaxmoto.yeh_chen.STATES[control]
    for angle in ("phi", "delta"):
        if angle in names:
            row = np.zeros(len(names))
            row[names.index(angle + "_dot")] = 1.0
            np.testing.assert_array_equal(A[names.index(angle)], row)


def test_fixed_control_equations_are_the_first_three_of_free_control():
    fixed, free = (jaxmoto.yeh_chen.equations_of_motion(P, 12.0, c) for c in ("fixed", "free"))
    np.testing.assert_array_equal(fixed.M, free.M[:3, :3])
    np.testing.assert_array_equal(fixed.C, free.C[:3, :3])
    np.testing.assert_array_equal(fixed.F[:, 0], -free.K[:3, 1])  # delta moved to the input side


def test_mass_matrix_is_symmetric_positive_definite_and_speed_independent(random_designs):
    for p in [P, *random_designs(5, 0, damper=(0.0, 3.0))]:
        M1 = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p, 2.0, "free").M)
        M2 = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p, 30.0, "free").M)
        np.testing.assert_array_equal(M1, M2)
        np.testing.assert_allclose(M1, M1.T, rtol=0, atol=0)
        assert np.all(np.linalg.eigvalsh(M1) > 0)


def test_gyroscopic_terms_are_skew_symmetric(random_designs):
    # Gyroscopic forces do no work, so the part of C due to wheel and flywheel spin must be
    # skew-symmetric whatever the derivation: a physical property, not our formula.
    for p in random_designs(4, 1, damper=(0.0, 3.0)):
        C = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p, 13.0, "free").C)
        C0 = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p.replace(iyy1=0.0, iyy2=0.0, iyy3=0.0), 13.0, "free").C)
        G = C - C0
        np.testing.assert_allclose(G, -G.T, atol=1e-12 * np.abs(G).max())
        assert np.abs(G).max() > 0


def test_tyre_and_damper_terms_are_symmetric_dissipation(random_designs):
    # The side forces' dependence on contact velocities derives from a Rayleigh function
    # (Ca/2U)(contact lateral velocity)^2, and the damper from (B/2) delta'^2: symmetric.
    p = random_designs(1, 2, damper=(0.0, 3.0))[0]
    C = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p, 9.0, "free").C)
    Cn = np.asarray(jaxmoto.yeh_chen.equations_of_motion(p.replace(Ca1=1e-9, Ca2=1e-9, B=0.0), 9.0, "free").C)
    D = C - Cn
    np.testing.assert_allclose(D, D.T, atol=1e-9 * np.abs(D).max())


@pytest.mark.parametrize("control", ["fixed", "free"])
def test_vmap_over_speeds_and_designs_equals_single_point_calls(random_designs, control):
    designs = random_designs(3, 4, damper=(0.0, 3.0))
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.array(xs), *designs)
    U = jnp.array([2.0, 11.0, 33.0])
    A = jax.vmap(lambda p, u: jaxmoto.state_matrix(p, u, control))(stacked, U)
    for i in range(3):
        # Batched and single-point programs may contract multiply-adds differently: last-bit
        # differences only.
        np.testing.assert_allclose(
            A[i],
            jaxmoto.state_matrix(designs[i], float(U[i]), control),
            rtol=1e-13,
            atol=1e-13 * float(np.abs(A[i]).max()),
        )


def test_state_matrix_is_jittable_and_differentiable_in_speed():
    f = jax.jit(lambda u: jaxmoto.state_matrix(P, u, "free"))
    np.testing.assert_allclose(f(10.0), jaxmoto.state_matrix(P, 10.0, "free"), rtol=1e-14)
    dA = jax.jacfwd(lambda u: jaxmoto.state_matrix(P, u, "free"))(10.0)
    h = 1e-5
    fd = (jaxmoto.state_matrix(P, 10.0 + h, "free") - jaxmoto.state_matrix(P, 10.0 - h, "free")) / (2 * h)
    np.testing.assert_allclose(dA, fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("control", ["fixed", "free"])
@pytest.mark.parametrize("U", SPEEDS)
def test_jax_eigenvalues_equal_numpy_lapack_and_come_in_conjugate_pairs(control, U):
    lam = np.asarray(jaxmoto.eigenvalues(P, U, control))
    A = np.asarray(jaxmoto.state_matrix(P, U, control))
    ref = np.linalg.eigvals(A)
    key = lambda z: (round(z.real, 6), round(z.imag, 6))  # noqa: E731
    scale = np.abs(ref).max()
    np.testing.assert_allclose(sorted(lam, key=key), sorted(ref, key=key), atol=1e-10 * scale)
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(lam.conj()), atol=1e-12 * scale)
    # trace(A) is the sum of the eigenvalues.
    assert np.sum(lam).real == pytest.approx(np.trace(A), rel=1e-12)
    assert abs(np.sum(lam).imag) < 1e-10 * scale


@pytest.mark.parametrize(("control", "U"), [("free", 7.0), ("fixed", 30.0)])
def test_step_response_settles_to_the_steady_state_gain(control, U):
    # Stable points: the state-space steady state x = -A^-1 B u must match steady_state,
    # which solves the reduced steady equations instead -- two independent paths.
    A = np.asarray(jaxmoto.state_matrix(P, U, control))
    B = np.asarray(jaxmoto.yeh_chen.input_matrix(P, U, control))
    xs = -np.linalg.solve(A, B)
    names = jaxmoto.yeh_chen.STATES[control]
    gains = jaxmoto.yeh_chen.steady_state(P, U, control)
    for j, inp in enumerate(jaxmoto.yeh_chen.INPUTS[control]):
        g = gains[inp]
        assert float(g["curvature"]) == pytest.approx(xs[names.index("r"), j] / U, rel=1e-10)
        assert float(g["roll"]) == pytest.approx(xs[names.index("phi"), j], rel=1e-10)
        assert float(g["sideslip"]) == pytest.approx(xs[names.index("v"), j] / U, rel=1e-10)
    # And simulate: the step response converges there (stable point).
    dt, x = 1e-3, np.zeros(len(names))
    Ad = jax.scipy.linalg.expm(jnp.asarray(A) * dt)
    Bd = np.linalg.solve(A, (np.asarray(Ad) - np.eye(len(names))) @ B)
    for _ in range(40000):
        x = np.asarray(Ad) @ x + Bd[:, 1]
    # 40 s is ~20 time constants of the slowest mode at these speeds.
    np.testing.assert_allclose(x, xs[:, 1], rtol=1e-6, atol=1e-6 * np.abs(xs[:, 1]).max())


def test_steering_torque_enters_only_the_steer_equation():
    F = np.asarray(jaxmoto.yeh_chen.equations_of_motion(P, 10.0, "free").F)
    np.testing.assert_array_equal(F[:, 0], [0.0, 0.0, 0.0, 1.0])


def test_unknown_control_is_a_clear_error():
    with pytest.raises(ValueError, match="control 'rigid'"):
        jaxmoto.state_matrix(P, 10.0, "rigid")


def test_parameters_must_be_a_params_instance():
    with pytest.raises(TypeError, match="Params"):
        jaxmoto.state_matrix(P.to_dict(), 10.0, "free")


def test_every_parameter_affects_the_model():
    # A change in any parameter must change some coefficient of free control; guards against
    # a symbol that is silently unused.
    p0 = P.replace(B=0.5)
    base = jaxmoto.yeh_chen.equations_of_motion(p0, 10.0, "free")
    for name in PARAMETER_NAMES:
        q = p0.replace(**{name: getattr(p0, name) * 1.01 + 1e-3})
        e = jaxmoto.yeh_chen.equations_of_motion(q, 10.0, "free")
        changed = any(not np.array_equal(a, b) for a, b in zip(base, e, strict=True))
        assert changed, name
